"""keypoints_check: validate incoming 2D keypoints, one status per frame.

Subscribes ``keypoints`` (physguide_msgs/Keypoints2D, any supported layout).
For every input frame it publishes one ``keypoints/status``
(physguide_msgs/TrackingStatus: success, reason, message) and, for usable
frames, the cleaned COCO-17 keypoints on ``keypoints/checked``. Malformed
frames (NaN, wrong lengths, unknown layout, duplicate or out-of-order stamps,
no person) are logged (throttled) and reported, never dropped silently.
"""

from __future__ import annotations

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from physguide_physics.node_runtime import CheckedParameters
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from physguide_msgs.msg import Keypoints2D, TrackingStatus

from ..conversions import coco17_to_keypoints_msg, keypoints_msg_to_arrays
from ..keypoints import CheckConfig, check_frame


class KeypointsCheckNode(CheckedParameters, Node):

    def __init__(self, *, node_name: str = 'keypoints_check', **kwargs):
        super().__init__(node_name, **kwargs)
        d = self.declare_parameter
        rule = CheckConfig()                       # the detection rule the estimator applies too
        d('min_confidence', rule.min_confidence, ParameterDescriptor(
            description='a keypoint counts as seen at or above this confidence',
            floating_point_range=[FloatingPointRange(from_value=0.0, to_value=1.0)]))
        d('min_keypoints', rule.min_keypoints, ParameterDescriptor(
            description='frames with fewer seen keypoints are reported as low_confidence',
            integer_range=[IntegerRange(from_value=1, to_value=17)]))
        d('reliable', True, ParameterDescriptor(
            description='reliable QoS on keypoints (false: best effort, for sensor-data publishers)',
            read_only=True))
        d('qos_depth', 100, ParameterDescriptor(description='queue depth', read_only=True))
        reliable = self.get_parameter('reliable').value
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=int(self.get_parameter('qos_depth').value),
                         reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT)
        events = SubscriptionEventCallbacks(incompatible_qos=self._on_incompatible_qos)
        self.create_subscription(Keypoints2D, 'keypoints', self._on_keypoints, qos,
                                 event_callbacks=events)
        self._pub = self.create_publisher(Keypoints2D, 'keypoints/checked', qos)
        self._status = self.create_publisher(TrackingStatus, 'keypoints/status', qos)
        self._last_stamp = None
        self.counts: dict[str, int] = {}

    def _on_incompatible_qos(self, _event) -> None:
        self.get_logger().error(
            'a keypoints publisher offers an incompatible QoS (likely best effort); '
            'set parameter reliable:=false to receive it')

    def _config(self) -> CheckConfig:
        return CheckConfig(min_confidence=float(self.get_parameter('min_confidence').value),
                           min_keypoints=int(self.get_parameter('min_keypoints').value))

    def _on_keypoints(self, msg: Keypoints2D) -> None:
        x, y, c, size, stamp = keypoints_msg_to_arrays(msg)
        verdict = check_frame(msg.layout, x, y, c, size, stamp, self._last_stamp, self._config())
        if verdict.reason not in ('duplicate_stamp', 'out_of_order'):
            self._last_stamp = stamp
        self.counts[verdict.reason] = self.counts.get(verdict.reason, 0) + 1
        status = TrackingStatus()
        status.header = msg.header
        status.success = verdict.ok
        status.tracking_error = -1.0
        status.reason = verdict.reason
        status.message = verdict.message
        if verdict.ok:
            self._pub.publish(coco17_to_keypoints_msg(msg.header, verdict.keypoints, size, msg.person_id))
        elif verdict.reason != 'no_person':
            self.get_logger().warning(f'frame {stamp} ns rejected: {verdict.reason}: {verdict.message}',
                                      throttle_duration_sec=1.0)
        self._status.publish(status)


def main(args=None) -> int:
    from physguide_physics.node_runtime import run_node
    return run_node(KeypointsCheckNode, args, label='keypoints_check: failed to start')


if __name__ == '__main__':
    raise SystemExit(main())
