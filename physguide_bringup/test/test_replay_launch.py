"""launch_testing: replay.launch.py bag:=<sample> plays the bag through the graph, records the
outputs and ends by itself; every input frame has a status in the recorded bag.

Runs where launch_testing is installed; skipped in pip mode, where
test/test_run_graph.py checks the same through physguide run.
"""

import sys
import tempfile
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

from physguide_bringup.bagio import bag_info  # noqa: E402
from physguide_bringup.sample import write_sample_bag  # noqa: E402
from physguide_msgs.msg import TrackingStatus  # noqa: E402

prepare_environment()
FRAMES = 60
WORK = Path(tempfile.mkdtemp(prefix='physguide-replay-launch-'))
SAMPLE, OUTPUT = WORK / 'sample', WORK / 'out'


@pytest.mark.launch_test
@launch_testing.markers.keep_alive
def generate_test_description():
    write_sample_bag(SAMPLE, frames=FRAMES)
    replay = IncludeLaunchDescription(
        PythonLaunchDescriptionSource(str(launch_dir() / 'replay.launch.py')),
        launch_arguments={'bag': str(SAMPLE), 'output': str(OUTPUT)}.items())
    return LaunchDescription([replay, launch_testing.actions.ReadyToTest()])


class TestReplayPublishes(unittest.TestCase):

    def test_status_topic_carries_data(self):
        rclpy.init()
        node = rclpy.create_node('replay_launch_probe')
        got = []
        node.create_subscription(TrackingStatus, 'keypoints/status', got.append, 100)
        try:
            self.assertTrue(spin_until(node, lambda: len(got) > 0, 60.0), 'no keypoints/status data')
        finally:
            node.destroy_node()
            rclpy.shutdown()


@launch_testing.post_shutdown_test()
class TestReplayOutputs(unittest.TestCase):

    def test_exit_codes(self, proc_info):
        launch_testing.asserts.assertExitCodes(proc_info)

    def test_every_frame_has_a_status(self):
        counts = {t.name: t.count for t in bag_info(OUTPUT).topics}
        self.assertEqual(counts['/keypoints/status'], FRAMES)
