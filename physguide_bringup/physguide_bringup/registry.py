"""The node executables physguide knows (ROS-free: names and import paths only).

Each entry maps an executable name (the console script, as ``ros2 run`` uses
it) to its ROS package and the module holding the node class. The graph runner
and the launch files use this table; adding a node means adding a line here
and a console script in its package's setup.py.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass


@dataclass(frozen=True)
class NodeSpec:
    """Where a node executable lives."""

    executable: str   #: console script name (``ros2 run <package> <executable>``)
    package: str      #: ROS package that installs it
    module: str       #: Python module with the node class and ``main()``
    cls: str          #: node class name; its constructor takes ``node_name=`` and rclpy Node kwargs
    summary: str      #: one line for ``physguide run --list``


NODES: dict[str, NodeSpec] = {spec.executable: spec for spec in (
    NodeSpec('bag_player', 'physguide_bringup', 'physguide_bringup.nodes.bag_player',
             'BagPlayerNode', 'plays a rosbag2 bag (MCAP or sqlite3) with its original stamps and /clock'),
    NodeSpec('bag_recorder', 'physguide_bringup', 'physguide_bringup.nodes.bag_recorder',
             'BagRecorderNode', 'records topics to a rosbag2 bag (MCAP by default)'),
    NodeSpec('keypoint_detector', 'physguide_perception', 'physguide_perception.nodes.keypoint_detector',
             'KeypointDetectorNode', 'images -> COCO-17 keypoints (MediaPipe Pose from its wheel), one result per image'),
    NodeSpec('keypoints_check', 'physguide_perception', 'physguide_perception.nodes.keypoints_check',
             'KeypointsCheckNode', 'validates 2D keypoints, converts layouts to coco17, one status per frame'),
    NodeSpec('motion_estimator', 'physguide_perception', 'physguide_perception.nodes.motion_estimator',
             'MotionEstimatorNode', 'keypoints + camera_info -> physics-guided diffusion over a sliding window'),
    NodeSpec('physics_tracker', 'physguide_physics', 'physguide_physics.nodes.tracker_node',
             'TrackerNode', 'MuJoCo humanoid tracking reference motions: track_motion service, joint_states, contacts'),
    NodeSpec('robot_retargeter', 'physguide_physics', 'physguide_physics.nodes.robot_retargeter_node',
             'RobotRetargeterNode', 'retargets joint_states (+ root_pose, contacts) onto a robot (G1, H1, any MJCF): '
                                    'robot/joint_states'),
)}


class UnknownExecutableError(KeyError):
    """An executable name that is not in :data:`NODES`."""

    def __str__(self) -> str:  # KeyError quotes its argument; give a readable message
        return self.args[0]


def lookup(executable: str) -> NodeSpec:
    """The spec of ``executable``; raises :class:`UnknownExecutableError` listing the known ones."""
    try:
        return NODES[executable]
    except KeyError:
        known = ', '.join(sorted(NODES))
        raise UnknownExecutableError(
            f'unknown node executable {executable!r}; known: {known}') from None


def load_class(spec: NodeSpec):
    """Import and return the node class of ``spec`` (imports rclpy)."""
    module = importlib.import_module(spec.module)
    return getattr(module, spec.cls)
