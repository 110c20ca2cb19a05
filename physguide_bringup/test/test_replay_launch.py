"""launch_testing: replay.launch.py bag:=<bag> plays the bag through the replay graph, records
the outputs and ends by itself; every input frame has its status in the recorded bag.

Runs where launch_testing is installed; skipped in pip mode, where test/test_run_graph.py
checks the same graph through physguide run.
"""

import sys
import tempfile
import time
import unittest
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from launch_common import SKIP_REASON, launch_dir, prepare_environment  # noqa: E402

pytest.importorskip('launch_testing', reason=SKIP_REASON)
pytest.importorskip('launch_ros', reason=SKIP_REASON)

import launch_testing.actions  # noqa: E402
import launch_testing.asserts  # noqa: E402
from launch import LaunchDescription  # noqa: E402
from launch.actions import IncludeLaunchDescription  # noqa: E402
from launch.launch_description_sources import PythonLaunchDescriptionSource  # noqa: E402

from physguide_bringup.bagio import read_messages  # noqa: E402
from physguide_bringup.sample import FAULTS, write_sample_bag  # noqa: E402

prepare_environment()
FRAMES = 60
WORK = Path(tempfile.mkdtemp(prefix='physguide-replay-launch-'))
SAMPLE, OUTPUT = WORK / 'sample', WORK / 'out'
DRAIN_S = 1.5                  # graph.drain_s of config/replay.yaml
EXPECTED = {i: {'no_person': 'no_person', 'wrong_length': 'invalid_input', 'duplicate_stamp': 'duplicate_stamp',
                'out_of_order': 'out_of_order'}[f] for i, f in FAULTS.items() if i < FRAMES and f != 'nan'}


@pytest.mark.launch_test
def generate_test_description():
    write_sample_bag(SAMPLE, frames=FRAMES)
    replay = IncludeLaunchDescription(
        PythonLaunchDescriptionSource(str(launch_dir() / 'replay.launch.py')),
        # the test ends the launch (launch_testing fails a launch that ends before its tests)
        launch_arguments={'bag': str(SAMPLE), 'output': str(OUTPUT), 'stop_when_played': 'false'}.items())
    return LaunchDescription([replay, launch_testing.actions.ReadyToTest()])


class TestReplayRuns(unittest.TestCase):

    def test_the_player_plays_the_bag_and_ends(self, proc_info):
        # the player ends by itself once the bag is played; the last outputs then reach the
        # recorder within the graph's drain time, and launch_testing stops the graph (the
        # recorder finalises its bag on the way out)
        proc_info.assertWaitForShutdown(process='bag_player', timeout=120)
        time.sleep(DRAIN_S)


@launch_testing.post_shutdown_test()
class TestReplayOutputs(unittest.TestCase):

    def test_exit_codes(self, proc_info):
        launch_testing.asserts.assertExitCodes(proc_info)

    def test_every_frame_has_its_status(self):
        from rclpy.serialization import deserialize_message

        from physguide_msgs.msg import TrackingStatus
        statuses = [deserialize_message(m.data, TrackingStatus)
                    for m in read_messages(OUTPUT, ['/keypoints/status'])]
        self.assertEqual(len(statuses), FRAMES)                     # keypoints_check: one status per frame
        self.assertEqual({i: s.reason for i, s in enumerate(statuses) if s.reason != 'ok'}, EXPECTED)

    def test_good_frames_are_passed_on(self):
        checked = list(read_messages(OUTPUT, ['/keypoints/checked']))
        self.assertEqual(len(checked), FRAMES - len(EXPECTED))
