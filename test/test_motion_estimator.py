"""motion_estimator and physics_tracker over real DDS: a synthetic keypoint bag of a test-split
clip through `physguide run` gives one joint_states message per input frame."""

import math

import numpy as np
import pytest
import yaml
from rclpy.serialization import deserialize_message

from helpers import physguide

from physguide_bringup.bagio import read_messages

from physguide_physics.datadir import default_mocap_dir

MOCAP = default_mocap_dir()
pytestmark = pytest.mark.skipif(MOCAP is None, reason='no motion capture data found (set PHYSGUIDE_DATA)')
CLIP = 'cmu_iclone__All_BVH__subjects__007__007_03'      # test split (CMU subject 7), a walk


@pytest.fixture(scope='module')
def synth_bag(tmp_path_factory):
    out = tmp_path_factory.mktemp('est')
    res = physguide('data', 'build', '--mocap', str(MOCAP), '--out', str(out / 'data'), '--only', CLIP,
                    '--no-progress', timeout=600)
    assert res.returncode == 0, res.stderr
    res = physguide('data', 'synth', '--clip', CLIP, '--data', str(out / 'data'), '-o', str(out / 'bag'),
                    '--seed', '3', timeout=300)
    assert res.returncode == 0, res.stderr
    return out


def _graph(tmp, bag, body, processes):
    cfg = {
        'graph': {'name': 'estimate', 'stop_when_finished': ['bag_player'], 'drain_s': 6.0,
                  'nodes': [{'name': 'bag_recorder', 'executable': 'bag_recorder'},
                            {'name': 'physics_tracker', 'executable': 'physics_tracker'},
                            {'name': 'motion_estimator', 'executable': 'motion_estimator',
                             'remappings': {'camera_pose': 'ground_truth/camera_pose'}},
                            {'name': 'bag_player', 'executable': 'bag_player'}]},
        'bag_recorder': {'ros__parameters': {'output': str(tmp / 'out'), 'storage': 'mcap', 'qos_depth': 1000,
                                             'topics': ['joint_states', 'contacts', 'motion/status',
                                                        'motion/kinematic']}},
        'physics_tracker': {'ros__parameters': {'body': body}},
        'motion_estimator': {'ros__parameters': {'body': body}},
        'bag_player': {'ros__parameters': {'bag': str(bag), 'wait_for_subscribers': True,
                                           'wait_for_topics': ['/keypoints', '/camera_info'],
                                           'topics': ['/keypoints', '/camera_info', '/ground_truth/camera_pose'],
                                           'rate': 1.0}},
    }
    path = tmp / 'graph.yaml'
    path.write_text(yaml.safe_dump(cfg))
    return path


def test_one_joint_state_per_input_frame(synth_bag, tmp_path):
    import json
    from physguide_msgs.msg import ContactArray, Keypoints2D, TrackingStatus
    from sensor_msgs.msg import JointState
    index = json.loads((synth_bag / 'data' / 'index.json').read_text())
    body = str(synth_bag / 'data' / 'bodies' / f'{index["clips"][0]["body"]}.json')
    res = physguide('run', '-c', str(_graph(tmp_path, synth_bag / 'bag', body, False)), timeout=600)
    assert res.returncode == 0, res.stderr
    out = tmp_path / 'out'

    def msgs(topic, cls, bag=out):
        return [deserialize_message(m.data, cls) for m in read_messages(bag, [topic])]
    inputs = msgs('/keypoints', Keypoints2D, synth_bag / 'bag')
    joints = msgs('/joint_states', JointState)
    statuses = msgs('/motion/status', TrackingStatus)
    contacts = msgs('/contacts', ContactArray)
    stamp = lambda m: (m.header.stamp.sec, m.header.stamp.nanosec)   # noqa: E731
    assert len(inputs) > 60
    assert [stamp(m) for m in joints] == [stamp(m) for m in inputs]        # one per input, same stamps
    assert sorted(stamp(m) for m in statuses) == [stamp(m) for m in inputs]
    assert all(math.isfinite(v) for m in joints for v in m.position)
    assert len(joints[0].name) == 49
    # a walk: some foot is on the floor in most frames
    feet = {'left_ankle', 'right_ankle', 'left_foot', 'right_foot'}
    stance = [any(c.in_contact and c.body_name in feet for c in ca.contacts) for ca in contacts]
    assert np.mean(stance) > 0.8                       # a walk: a foot is on the floor
