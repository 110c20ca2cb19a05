"""robot_retargeter: the simulated human's motion retargeted onto a humanoid robot, live, as a ROS 2 node.

Subscribes ``joint_states`` (sensor_msgs/JointState, the humanoid's hinge names, as the
physics_tracker publishes them), ``root_pose`` (geometry_msgs/PoseStamped), ``contacts``
(physguide_msgs/ContactArray) and ``tracking_status`` (physguide_msgs/TrackingStatus); the
parts of a frame are matched by stamp (see :mod:`physguide_physics.robot.stream`).
Publishes, one per input frame and with its stamp: ``robot/joint_states`` (sensor_msgs/JointState,
the robot model's joint names), ``robot/status`` (physguide_msgs/TrackingStatus: success false
and a reason when the command is held), ``robot/root_pose`` (the robot's floating base, for a
viewer) and, when ``publish_trajectory`` is set, ``robot/joint_trajectory``
(trajectory_msgs/JointTrajectory: the command and ``trajectory_horizon`` constant-velocity points).
When no input arrives for ``input_timeout`` seconds, one ``robot/status`` with reason
``input_lost`` is published and the robot holds its last command; the next input resumes from it,
rate-limited.
"""

from __future__ import annotations

import time

import numpy as np
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.node import Node
from ..node_runtime import CheckedParameters
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from builtin_interfaces.msg import Duration
from geometry_msgs.msg import PoseStamped
from sensor_msgs.msg import JointState
from std_msgs.msg import Header, String

from physguide_msgs.msg import ContactArray, TrackingStatus

from ..conversions import foot_contacts, joint_state, pose_to_qpos, root_pose, stamp_ns
from ..humanoid import BodyDims, build_humanoid
from ..body import body_from_json
from ..robot.retarget import RetargetConfig, RobotRetargeter
from ..robot.safety import SafetyConfig
from ..robot.stream import FrameAssembler, StreamRetargeter


def _stamp(ns: int):
    from builtin_interfaces.msg import Time
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


class RobotRetargeterNode(CheckedParameters, Node):

    def __init__(self, *, node_name: str = 'robot_retargeter', **kwargs):
        super().__init__(node_name, **kwargs)
        d = self.declare_parameter
        ro = dict(read_only=True)
        d('robot', 'g1', ParameterDescriptor(
            description='robot mapping: g1, h1 (shipped) or a mapping YAML file', **ro))
        d('model', '', ParameterDescriptor(
            description='robot MJCF; empty: the mapping\'s model in the data folder (../shared/data/robots)', **ro))
        d('data_dir', '', ParameterDescriptor(description='data folder; empty: $PHYSGUIDE_DATA or ../shared/data',
                                              **ro))
        d('body', '', ParameterDescriptor(
            description='human body JSON (bodies/<id>.json), the same as the physics_tracker\'s; empty: a '
                        'standard body of the given height and mass', **ro))
        d('height', 1.75, ParameterDescriptor(description='standing height (m) of the standard human body',
                                             floating_point_range=[FloatingPointRange(from_value=0.5, to_value=2.6)],
                                             **ro))
        d('mass', 0.0, ParameterDescriptor(description='human body mass (kg); 0: from height at BMI 22', **ro))
        defaults = RetargetConfig()
        d('fps', defaults.fps, ParameterDescriptor(description='input frame rate (Hz)', **ro))
        d('iterations', defaults.iterations, ParameterDescriptor(
            description='QP steps per frame', integer_range=[IntegerRange(from_value=1, to_value=50)], **ro))
        d('velocity_scale', defaults.velocity_scale, ParameterDescriptor(
            description='fraction of the mapping\'s joint velocity limits allowed',
            floating_point_range=[FloatingPointRange(from_value=0.01, to_value=1.0)], **ro))
        d('cutoff_hz', SafetyConfig().cutoff_hz, ParameterDescriptor(
            description='low-pass cutoff (Hz) on the human pose before the solver; 0: off', **ro))
        d('limit_margin', SafetyConfig().margin, ParameterDescriptor(
            description='rad kept clear of every joint limit by the safety stage', **ro))
        d('use_root_pose', True, ParameterDescriptor(
            description='wait for root_pose of each frame; false: the pelvis stands upright at the origin', **ro))
        d('use_contacts', True, ParameterDescriptor(
            description='wait for contacts of each frame; false: contact from the human sole height and speed',
            **ro))
        d('use_tracking_status', True, ParameterDescriptor(
            description='wait for tracking_status of each frame and hold the robot on a failed one', **ro))
        d('sync_timeout', 0.2, ParameterDescriptor(
            description='s a frame waits for its other parts before it is retargeted with what arrived', **ro))
        d('input_timeout', 0.5, ParameterDescriptor(
            description='s without input after which status input_lost is published (the robot holds)', **ro))
        d('publish_trajectory', True, ParameterDescriptor(description='also publish robot/joint_trajectory', **ro))
        d('trajectory_horizon', 3, ParameterDescriptor(
            description='points after the command in robot/joint_trajectory (one frame apart)',
            integer_range=[IntegerRange(from_value=0, to_value=30)], **ro))
        d('frame_id', 'world', ParameterDescriptor(description='frame of robot/root_pose', **ro))
        d('qos_depth', 100, ParameterDescriptor(description='depth of the input and output queues', **ro))
        gp = lambda n: self.get_parameter(n).value  # noqa: E731
        body = gp('body')
        dims = body_from_json(body) if body else BodyDims.standard(float(gp('height')),
                                                                   float(gp('mass')) or None)
        cfg = RetargetConfig(fps=float(gp('fps')), iterations=int(gp('iterations')),
                             velocity_scale=float(gp('velocity_scale')))
        rt = RobotRetargeter(gp('robot'), build_humanoid(dims), model=gp('model') or None, config=cfg,
                             data_dir=gp('data_dir') or None)
        self.stream = StreamRetargeter(rt, SafetyConfig(cutoff_hz=float(gp('cutoff_hz')),
                                                        margin=float(gp('limit_margin'))))
        wait = tuple(p for p, use in (('root', gp('use_root_pose')), ('contacts', gp('use_contacts')),
                                      ('status', gp('use_tracking_status'))) if use)
        self.assembler = FrameAssembler(wait_for=wait, timeout=float(gp('sync_timeout')))
        self.input_timeout = float(gp('input_timeout'))
        self.horizon = int(gp('trajectory_horizon')) if gp('publish_trajectory') else -1
        self.frame_id = gp('frame_id')
        depth = int(gp('qos_depth'))
        self._pub = self.create_publisher(JointState, 'robot/joint_states', depth)
        self._status = self.create_publisher(TrackingStatus, 'robot/status', depth)
        self._root = self.create_publisher(PoseStamped, 'robot/root_pose', depth)
        self._traj = None
        if self.horizon >= 0:
            from trajectory_msgs.msg import JointTrajectory
            self._traj = self.create_publisher(JointTrajectory, 'robot/joint_trajectory', depth)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.create_publisher(String, 'robot/model', latched).publish(String(data=rt.model_path))
        self.create_subscription(JointState, 'joint_states', self._on_joints, depth)
        self.create_subscription(PoseStamped, 'root_pose', self._on_root, depth)
        self.create_subscription(ContactArray, 'contacts', self._on_contacts, depth)
        self.create_subscription(TrackingStatus, 'tracking_status', self._on_status, depth)
        self._last_input = None
        self._lost = False
        self.create_timer(0.05, self._on_timer)
        self.get_logger().info(
            f'robot {rt.mapping.name} ({rt.model_path}, {len(rt.joint_names)} joints); human {dims.height:.2f} m; '
            f'scales leg {rt.leg_scale:.3f}, arm {rt.arm_scale:.3f}; waiting for joint_states'
            + (f' + {", ".join(wait)}' if wait else ''))

    # --- inputs ------------------------------------------------------------------------------------

    def _add(self, part: str, header, value) -> None:
        now = time.monotonic()
        self._last_input = now
        if not self.assembler.add(part, stamp_ns(header.stamp), value, now):
            if part == 'joints':
                self._publish_status(stamp_ns(header.stamp), False, 'out_of_order',
                                     'a frame at or before the last retargeted stamp', 0.0)
            return
        self._drain(now)

    def _on_joints(self, msg: JointState) -> None:
        self._add('joints', msg.header, (list(msg.name), np.asarray(msg.position, dtype=np.float64)))

    def _on_root(self, msg: PoseStamped) -> None:
        self._add('root', msg.header, pose_to_qpos(msg.pose))

    def _on_contacts(self, msg: ContactArray) -> None:
        self._add('contacts', msg.header, foot_contacts(msg))

    def _on_status(self, msg: TrackingStatus) -> None:
        self._add('status', msg.header, bool(msg.success))

    def _on_timer(self) -> None:
        now = time.monotonic()
        self._drain(now)
        if self._last_input is not None and not self._lost and now - self._last_input > self.input_timeout:
            self._lost = True
            self.stream.input_lost()
            self._publish_status(self.get_clock().now().nanoseconds, False, 'input_lost',
                                 f'no input for {self.input_timeout:g} s: holding the last command', 0.0)

    # --- outputs -----------------------------------------------------------------------------------

    def _drain(self, now: float) -> None:
        for frame in self.assembler.ready(now):
            self._lost = False
            cmd = self.stream.process(frame)
            header = Header(stamp=_stamp(cmd.stamp_ns), frame_id=self.frame_id)
            names = self.stream.rt.joint_names
            self._pub.publish(joint_state(header, names, cmd.positions, cmd.velocities))
            self._root.publish(root_pose(header, cmd.base))
            if self._traj is not None:
                self._publish_trajectory(header, names, cmd)
            self._publish_status(cmd.stamp_ns, cmd.ok, cmd.reason, cmd.message, cmd.effector_error)

    def _publish_trajectory(self, header, names, cmd) -> None:
        from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
        dt = 1.0 / self.stream.rt.config.fps
        msg = JointTrajectory(header=header, joint_names=list(names))
        for k, pos in enumerate(self.stream.trajectory(cmd, self.horizon, dt)):
            ns = int(round(k * dt * 1e9))
            msg.points.append(JointTrajectoryPoint(
                positions=[float(v) for v in pos], velocities=[float(v) for v in cmd.velocities],
                time_from_start=Duration(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)))
        self._traj.publish(msg)

    def _publish_status(self, ns: int, ok: bool, reason: str, message: str, error: float) -> None:
        msg = TrackingStatus()
        msg.header = Header(stamp=_stamp(ns), frame_id=self.frame_id)
        msg.success, msg.reason, msg.message = bool(ok), reason, message
        msg.tracking_error = float(error)
        msg.resets = int(self.stream.holds)
        self._status.publish(msg)


def main(args=None) -> int:
    from ..node_runtime import run_node
    return run_node(RobotRetargeterNode, args, label='robot_retargeter: failed to start')


if __name__ == '__main__':
    raise SystemExit(main())
