"""launch_testing: graph.launch.py starts the live graph; it answers every keypoint frame.

Runs where launch_testing is installed (a ROS 2 Jazzy/Kilted install); skipped
in pip mode, where test/test_run_graph.py checks the same through physguide run.
"""

import sys
import time
import unittest
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from launch_common import SKIP_REASON, launch_dir, prepare_environment, spin_until  # noqa: E402

pytest.importorskip('launch_testing', reason=SKIP_REASON)
pytest.importorskip('launch_ros', reason=SKIP_REASON)

import launch_testing.actions  # noqa: E402
import launch_testing.asserts  # noqa: E402
import launch_testing.markers  # noqa: E402
import rclpy  # noqa: E402
from launch import LaunchDescription  # noqa: E402
from launch.actions import IncludeLaunchDescription  # noqa: E402
from launch.launch_description_sources import PythonLaunchDescriptionSource  # noqa: E402

from physguide_msgs.msg import Keypoints2D, TrackingStatus  # noqa: E402

prepare_environment()
FRAMES = 10


@pytest.mark.launch_test
def generate_test_description():
    graph = IncludeLaunchDescription(PythonLaunchDescriptionSource(str(launch_dir() / 'graph.launch.py')))
    return LaunchDescription([graph, launch_testing.actions.ReadyToTest()])


class TestGraphAnswersKeypoints(unittest.TestCase):

    @classmethod
    def setUpClass(cls):
        rclpy.init()
        cls.node = rclpy.create_node('graph_launch_probe')

    @classmethod
    def tearDownClass(cls):
        cls.node.destroy_node()
        rclpy.shutdown()

    def test_one_status_per_frame(self):
        statuses, checked = [], []
        self.node.create_subscription(TrackingStatus, 'keypoints/status', statuses.append, 100)
        self.node.create_subscription(Keypoints2D, 'keypoints/checked', checked.append, 100)
        pub = self.node.create_publisher(Keypoints2D, 'keypoints', 100)
        self.assertTrue(spin_until(self.node, lambda: pub.get_subscription_count() > 0, 30.0),
                        'keypoints_check did not subscribe to keypoints')
        time.sleep(0.5)
        for i in range(FRAMES):
            m = Keypoints2D(layout='coco17', person_id=0, image_width=640, image_height=480)
            m.header.stamp.sec = 10 + i
            m.x, m.y, m.confidence = [320.0] * 17, [240.0] * 17, [0.9] * 17
            if i == 3:
                m.x = m.x[:5]                       # malformed: must still get a status
            pub.publish(m)
        self.assertTrue(spin_until(self.node, lambda: len(statuses) >= FRAMES, 30.0),
                        f'{len(statuses)} of {FRAMES} statuses')
        self.assertEqual([s.header.stamp.sec for s in statuses], [10 + i for i in range(FRAMES)])
        self.assertEqual(statuses[3].reason, 'invalid_input')
        self.assertEqual(len(checked), FRAMES - 1)


@launch_testing.post_shutdown_test()
class TestGraphShutdown(unittest.TestCase):

    def test_exit_codes(self, proc_info):
        launch_testing.asserts.assertExitCodes(proc_info)
