"""launch_testing: graph.launch.py starts the live graph (keypoints_check, motion_estimator,
physics_tracker); fed the shipped sample walk, every node answers every frame.

Runs where launch_testing is installed (a ROS 2 Jazzy/Kilted install); skipped in pip mode,
where test/test_shipped_graphs.py checks the same graph through physguide run.
"""

import sys
import unittest
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from launch_common import SKIP_REASON, Probe, launch_dir, prepare_environment  # noqa: E402

pytest.importorskip('launch_testing', reason=SKIP_REASON)
pytest.importorskip('launch_ros', reason=SKIP_REASON)

import launch_testing.actions  # noqa: E402
import launch_testing.asserts  # noqa: E402
from launch import LaunchDescription  # noqa: E402
from launch.actions import IncludeLaunchDescription  # noqa: E402
from launch.launch_description_sources import PythonLaunchDescriptionSource  # noqa: E402

prepare_environment()
NODES = {'keypoints_check', 'motion_estimator', 'physics_tracker'}


@pytest.mark.launch_test
def generate_test_description():
    graph = IncludeLaunchDescription(PythonLaunchDescriptionSource(str(launch_dir() / 'graph.launch.py')))
    return LaunchDescription([graph, launch_testing.actions.ReadyToTest()])


class TestGraphAnswersEveryFrame(unittest.TestCase):

    @classmethod
    def setUpClass(cls):
        cls.probe = Probe('graph_launch_probe')

    @classmethod
    def tearDownClass(cls):
        cls.probe.close()

    def test_every_node_answers_every_frame(self):
        from geometry_msgs.msg import PoseStamped
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rclpy.serialization import deserialize_message
        from sensor_msgs.msg import CameraInfo, JointState

        from physguide_bringup.bagio import read_messages
        from physguide_bringup.demo import SAMPLE
        from physguide_msgs.msg import ContactArray, Keypoints2D, TrackingStatus
        p = self.probe
        outputs = {'keypoints/status': TrackingStatus, 'keypoints/checked': Keypoints2D,
                   'motion/status': TrackingStatus, 'joint_states': JointState, 'contacts': ContactArray,
                   'tracking_status': TrackingStatus, 'root_pose': PoseStamped}
        got = {t: p.count(t, m) for t, m in outputs.items()}
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        types = {'/keypoints': Keypoints2D, '/camera_info': CameraInfo, '/ground_truth/camera_pose': PoseStamped}
        names = {'/keypoints': 'keypoints', '/camera_info': 'camera_info', '/ground_truth/camera_pose': 'camera_pose'}
        pubs = {t: p.node.create_publisher(m, names[t], qos) for t, m in types.items()}
        # ready when the nodes under test subscribe to the inputs and publish the outputs
        missing = p.wait_for_graph(
            subscribers={'/keypoints': {'keypoints_check', 'motion_estimator'}, '/camera_info': {'motion_estimator'}},
            publishers={'/keypoints/status': {'keypoints_check'}, '/motion/status': {'motion_estimator'},
                        '/joint_states': {'physics_tracker'}, '/contacts': {'physics_tracker'},
                        '/tracking_status': {'physics_tracker'}})
        self.assertEqual(missing, '', 'the graph did not come up')
        p.spin_until(lambda: False, 1.0)                  # our subscriptions are matched meanwhile
        msgs = list(read_messages(SAMPLE, list(types)))
        frames = sum(m.topic == '/keypoints' for m in msgs)
        for m in msgs:
            pubs[m.topic].publish(deserialize_message(m.data, types[m.topic]))
            if m.topic == '/keypoints':
                p.spin_until(lambda: False, 1 / 30)
        self.assertTrue(p.spin_until(lambda: len(got['motion/status']) >= frames
                                     and len(got['keypoints/status']) >= frames, 60.0),
                        f'{len(got["keypoints/status"])} keypoints/status and {len(got["motion/status"])} '
                        f'motion/status of {frames} frames')
        p.spin_until(lambda: False, 2.0)                  # anything late or doubled arrives meanwhile
        stamps = lambda topic: [(s.header.stamp.sec, s.header.stamp.nanosec) for s in got[topic]]  # noqa: E731
        # keypoints_check and motion_estimator: exactly one status per frame, at its stamp
        self.assertEqual(len(set(stamps('keypoints/status'))), frames)
        self.assertEqual(len(got['keypoints/status']), frames)
        self.assertEqual(len(set(stamps('motion/status'))), frames)
        self.assertEqual(len(got['motion/status']), frames)
        self.assertGreater(len(got['keypoints/checked']), 0.9 * frames)
        # physics_tracker: a joint state, contacts, root pose and status per committed frame
        n = len(got['joint_states'])
        self.assertGreater(n, 0.8 * frames)
        self.assertEqual(len(set(stamps('joint_states'))), n)
        for topic in ('contacts', 'tracking_status', 'root_pose'):
            self.assertEqual(len(got[topic]), n, topic)
        ok = sum(s.reason == 'ok' for s in got['tracking_status'])
        self.assertGreater(ok, 0.8 * frames)
        self.assertTrue(any(c.in_contact for a in got['contacts'] for c in a.contacts), 'no foot ever in contact')


@launch_testing.post_shutdown_test()
class TestGraphShutdown(unittest.TestCase):

    def test_exit_codes(self, proc_info):
        launch_testing.asserts.assertExitCodes(proc_info)
