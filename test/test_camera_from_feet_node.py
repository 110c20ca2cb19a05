"""motion_estimator estimates its camera from the person's feet when asked (real DDS, real graph):
the shipped sample walk played without its camera pose, through `physguide run`."""

import math
from collections import Counter

import numpy as np

from helpers import CONFIG, physguide

from physguide_bringup.bagio import decode_messages
from physguide_bringup.demo import SAMPLE, SAMPLE_BODY
from physguide_physics.rotations import quat_to_matrix


def _pitch_roll(q):
    rot = quat_to_matrix(np.array([q.w, q.x, q.y, q.z])).T
    return math.degrees(-math.asin(rot[2, 2])), math.degrees(math.atan2(rot[0, 2], -rot[1, 2]))


def test_camera_from_feet_in_the_graph(tmp_path):
    out = tmp_path / 'run'
    res = physguide('run', '-c', str(CONFIG / 'demo.yaml'), '-p', f'bag_player.bag={SAMPLE}',
                    '-p', f'bag_recorder.output={out}', '-p', f'motion_estimator.body={SAMPLE_BODY}',
                    '-p', f'physics_tracker.body={SAMPLE_BODY}', '-p', 'motion_estimator.camera_from_feet=true',
                    '-p', 'bag_player.topics=[/keypoints, /camera_info]',          # no camera pose given
                    '-p', 'bag_player.wait_for_topics=[/keypoints, /camera_info, /motion/status, /joint_states]',
                    '-p', 'bag_recorder.topics=[joint_states, motion/status, motion/camera_pose]', timeout=240)
    assert res.returncode == 0, res.stderr[-3000:]
    assert 'camera from the feet over' in res.stderr
    statuses = [m for _, m in decode_messages(out, ['/motion/status'])]
    n_in = sum(1 for _ in decode_messages(SAMPLE, ['/keypoints']))
    assert len(statuses) == n_in                      # the frames waited for the estimate, none lost
    reasons = Counter(m.reason for m in statuses)
    assert reasons['ok'] >= 0.8 * n_in, reasons
    poses = [m.pose for _, m in decode_messages(out, ['/motion/camera_pose'])]
    assert len(poses) == 1                            # the pose in use, published once
    truth = next(m for _, m in decode_messages(SAMPLE, ['/ground_truth/camera_pose'])).pose
    assert abs(poses[0].position.z - truth.position.z) < 0.2
    (p, r), (tp, tr) = _pitch_roll(poses[0].orientation), _pitch_roll(truth.orientation)
    assert abs(p - tp) < 3.0 and abs(r - tr) < 3.0
