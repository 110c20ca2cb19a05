"""physics_tracker: the MuJoCo character that follows reference motions, as a ROS 2 node.

Service ``track_motion`` (physguide_msgs/TrackMotion): simulate the uncommitted window (or its
first ``simulate_frames``) from the committed state; with ``commit_frames`` = k > 0 the first k
frames are committed and published (with ``tentative``, only when every one of them tracks; the
response's ``committed`` says whether they were): ``joint_states`` (sensor_msgs/JointState, URDF joint names), ``contacts``
(physguide_msgs/ContactArray), ``tracking_status`` (physguide_msgs/TrackingStatus), ``markers``
(visualization_msgs/MarkerArray), ``root_pose`` (geometry_msgs/PoseStamped, the pelvis in the
world, which joint_states does not carry) and, when tf2_ros is importable, the world -> pelvis
transform. ``robot_description`` (std_msgs/String, latched) carries the URDF and ``body``
(std_msgs/String, latched) the body as JSON (the format of ``bodies/<id>.json``), so that a
recorded run carries the body it was made with (``physguide export`` reads it).
Service ``reset`` (std_srvs/Trigger) forgets the committed state.
"""

from __future__ import annotations

import json
import threading

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.node import Node
from ..node_runtime import CheckedParameters
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from geometry_msgs.msg import PoseStamped
from visualization_msgs.msg import MarkerArray
from sensor_msgs.msg import JointState
from std_msgs.msg import Header, String
from std_srvs.srv import Trigger

from physguide_msgs.msg import ContactArray, TrackingStatus
from physguide_msgs.srv import TrackMotion

from ..conversions import (contact_array, doubles, joint_state, reference_from_request,
                           root_pose, skeleton_markers)
from ..body import body_to_json, load_body
from ..humanoid import build_humanoid
from ..skeleton import JOINTS
from ..tracker import STANCE_FOOT_RANGES, Tracker, TrackerConfig


def _stance_range(name: str) -> list:
    lo, hi = STANCE_FOOT_RANGES[name]
    return [FloatingPointRange(from_value=lo, to_value=hi)]


class TrackerNode(CheckedParameters, Node):

    def __init__(self, *, node_name: str = 'physics_tracker', **kwargs):
        super().__init__(node_name, **kwargs)
        d = self.declare_parameter
        ro = dict(read_only=True)
        d('body', '', ParameterDescriptor(
            description='body JSON written by physguide data build (bodies/<id>.json); empty: a standard '
                        'body of the given height and mass', **ro))
        d('height', 1.75, ParameterDescriptor(description='standing height (m) of the standard body',
                                             floating_point_range=[FloatingPointRange(from_value=0.5, to_value=2.6)],
                                             **ro))
        d('mass', 0.0, ParameterDescriptor(description='body mass (kg); 0: from height at BMI 22', **ro))
        defaults = TrackerConfig()
        d('fps', defaults.fps, ParameterDescriptor(description='reference frame rate (Hz)', floating_point_range=[
            FloatingPointRange(from_value=1.0, to_value=1000.0)], **ro))
        d('substeps', defaults.substeps, ParameterDescriptor(description='MuJoCo steps per frame (at least 1)',
                                                             integer_range=[IntegerRange(from_value=1, to_value=1000)],
                                                             **ro))
        d('residual_force', defaults.residual_force, ParameterDescriptor(
            description='bound of the residual root force, times body weight (< 1: cannot float)', **ro))
        d('residual_torque', defaults.residual_torque, ParameterDescriptor(
            description='bound of the residual root torque, times body weight times height', **ro))
        d('fail_error', defaults.fail_error, ParameterDescriptor(
            description='mean joint distance (m) above which a frame fails and the character is re-seeded',
            **ro))
        d('reseed_blend', defaults.reseed_blend, ParameterDescriptor(
            description='after a re-seed the published pose glides into the re-seeded character over up to this '
                        'many frames (0: it jumps)', integer_range=[IntegerRange(from_value=0, to_value=300)], **ro))
        d('foot_hz', defaults.foot_hz, ParameterDescriptor(
            description='swing-foot placement: a foot off the floor is pulled toward the reference\'s by its leg\'s '
                        'hinges, a PD of this bandwidth (Hz); 0: off. About 6 helps clean motion capture; estimated '
                        'motion is tracked better without it', floating_point_range=[
                            FloatingPointRange(from_value=0.0, to_value=30.0)], **ro))
        d('stance_foot', defaults.stance_foot, ParameterDescriptor(
            description='ankle strategy: share of the world pitch and roll between the simulated and the '
                        'reference foot added to the ankle servos\' targets of each foot on the floor, so the sole '
                        'stands as the reference\'s while the body leans (1, the default: all the way; 0: off)',
            floating_point_range=_stance_range('stance_foot'), **ro))
        d('stance_foot_tilt', defaults.stance_foot_tilt, ParameterDescriptor(
            description='ankle strategy: a foot is left alone while the reference\'s sole is tilted more than this '
                        '(rad) from level (a heel strike, a push-off)',
            floating_point_range=_stance_range('stance_foot_tilt'), **ro))
        d('stance_foot_height', defaults.stance_foot_height, ParameterDescriptor(
            description='ankle strategy: a foot is left alone while the reference foot\'s lowest point is more '
                        'than this (m) above the floor',
            floating_point_range=_stance_range('stance_foot_height'), **ro))
        d('frame_id', 'world', ParameterDescriptor(description='world frame of the outputs', **ro))
        d('publish_tf', True, ParameterDescriptor(description='publish world -> pelvis on /tf when tf2_ros '
                                                              'is installed'))
        gp = self.get_parameter
        dims = load_body(gp('body').value, float(gp('height').value), float(gp('mass').value))
        self.humanoid = build_humanoid(dims)
        cfg = TrackerConfig(fps=float(gp('fps').value), substeps=int(gp('substeps').value),
                            residual_force=float(gp('residual_force').value),
                            residual_torque=float(gp('residual_torque').value),
                            fail_error=float(gp('fail_error').value),
                            reseed_blend=int(gp('reseed_blend').value), foot_hz=float(gp('foot_hz').value),
                            stance_foot=float(gp('stance_foot').value),
                            stance_foot_tilt=float(gp('stance_foot_tilt').value),
                            stance_foot_height=float(gp('stance_foot_height').value))
        self.tracker = Tracker(self.humanoid, cfg)
        self.frame_id = gp('frame_id').value
        self._lock = threading.Lock()
        self._last_q = None
        self.resets = 0
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.create_publisher(String, 'robot_description', latched).publish(String(data=self.humanoid.urdf))
        self.create_publisher(String, 'body', latched).publish(String(data=body_to_json(dims)))
        self._joints = self.create_publisher(JointState, 'joint_states', 100)
        self._contacts = self.create_publisher(ContactArray, 'contacts', 100)
        self._status = self.create_publisher(TrackingStatus, 'tracking_status', 100)
        self._markers = self.create_publisher(MarkerArray, 'markers', 10)
        self._root = self.create_publisher(PoseStamped, 'root_pose', 100)
        self._tf = None
        if gp('publish_tf').value:
            try:
                from tf2_ros import TransformBroadcaster
                self._tf = TransformBroadcaster(self)
            except ImportError:
                self.get_logger().info('tf2_ros is not installed: no /tf (joint_states and markers are published)')
        self.create_service(TrackMotion, 'track_motion', self._on_track)
        self.create_service(Trigger, 'reset', self._on_reset)
        self.get_logger().info(f'humanoid {dims.height:.2f} m, {dims.mass:.1f} kg, '
                               f'{len(self.humanoid.hinges)} hinges; {cfg.fps * cfg.substeps:.0f} Hz simulation')

    def _on_reset(self, _req, resp):
        with self._lock:
            self.tracker.reset()
            self._last_q = None
        resp.success, resp.message = True, 'committed state cleared'
        return resp

    def _on_track(self, req, resp):
        names = self.humanoid.qpos_names()
        ref, fallback, why = reference_from_request(req, names)
        if ref is None:
            resp.accepted, resp.message = False, why
            self.get_logger().warning(f'track_motion rejected: {why}', throttle_duration_sec=1.0)
            return resp
        frame = req.frame_id or self.frame_id
        with self._lock:
            try:
                res = self.tracker.simulate(ref, commit=int(req.commit_frames),
                                            frames=int(req.simulate_frames) or None,
                                            fallback=fallback, tentative=bool(req.tentative),
                                            # contact lists only where they are answered or published
                                            contacts=not req.motion_only or req.commit_frames > 0)
            except ValueError as err:          # e.g. a window with no finite frame at all
                resp.accepted, resp.message = False, str(err)
                return resp
            n = len(res.qpos)
            resp.accepted = True
            resp.message = 'ok'
            resp.tracked_qpos = doubles(res.qpos)
            resp.success = [bool(s) for s in res.success]
            resp.fallback = bool(res.fallback)
            resp.committed = bool(res.committed)
            contacts = [] if req.motion_only else [
                contact_array(Header(stamp=req.frame_stamps[k], frame_id=frame), res.contacts[k]) for k in range(n)]
            if not req.motion_only:
                resp.joint_names = list(JOINTS)
                resp.tracked_joint_positions = doubles(res.joints)
                resp.contacts = contacts
            if req.commit_frames and res.committed:
                self._publish(req, res, int(req.commit_frames), frame, contacts)
        return resp

    def _publish(self, req, res, k: int, frame: str, contacts: list) -> None:
        """The first ``k`` frames out (``contacts``: their ContactArrays when already made)."""
        fps = self.tracker.config.fps
        hinges = self.humanoid.hinges
        shown = res.output if res.output is not None else res.qpos     # glided after a re-seed
        for i in range(k):
            header = Header(stamp=req.frame_stamps[i], frame_id=frame)
            q = shown[i]
            prev = self._last_q if self._last_q is not None else q
            vel = (q[7:] - prev[7:]) * fps
            self._joints.publish(joint_state(header, hinges, q[7:], vel))
            self._contacts.publish(contacts[i] if i < len(contacts) else contact_array(header, res.contacts[i]))
            status = TrackingStatus()
            status.header = header
            status.success = bool(res.success[i])
            status.tracking_error = float(res.error[i])
            if res.reasons[i] in ('tracking_error', 'fall', 'unstable'):
                self.resets += 1
            status.resets = self.resets
            status.reason = res.reasons[i]
            self._status.publish(status)
            self._root.publish(root_pose(header, q))
            self._last_q = q
            if self._tf is not None:
                self._tf.sendTransform(_root_transform(header, q))
        last = Header(stamp=req.frame_stamps[k - 1], frame_id=frame)
        self._markers.publish(skeleton_markers(last, res.joints[k - 1], res.contacts[k - 1]))


def _root_transform(header, q):
    from geometry_msgs.msg import TransformStamped
    t = TransformStamped()
    t.header = header
    t.child_frame_id = 'pelvis'
    t.transform.translation.x, t.transform.translation.y, t.transform.translation.z = (float(v) for v in q[:3])
    t.transform.rotation.w, t.transform.rotation.x, t.transform.rotation.y, t.transform.rotation.z = \
        (float(v) for v in q[3:7])
    return t


def main(args=None) -> int:
    from ..node_runtime import run_node
    return run_node(TrackerNode, args, label='physics_tracker: failed to start')


if __name__ == '__main__':
    raise SystemExit(main())
