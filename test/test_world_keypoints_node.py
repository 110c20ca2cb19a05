"""The detector's 3D keypoints through the real graph (`physguide run`, DDS, MuJoCo): the shipped
sample walk with a keypoints/world message per frame (synthetic, from its ground truth) is
estimated with them; with `world_keypoints` false, or without the topic, from 2D alone; 3D
messages of the wrong length are logged and the frames still get their statuses. And the
encoder mean's window as the tracker's fallback, through the tracker node."""

from collections import Counter

import numpy as np
import pytest
import yaml
from builtin_interfaces.msg import Time
from rclpy.serialization import serialize_message
from std_msgs.msg import Header

from helpers import physguide

from physguide_bringup.bagio import BagWriter, decode_messages, read_messages
from physguide_bringup.demo import SAMPLE, SAMPLE_BODY
from physguide_perception.conversions import world_to_keypoints3d_msg
from physguide_physics.rotations import quat_to_matrix
from physguide_physics.skeleton import JOINTS
from physguide_physics.synth import observe_3d

TOPICS = ['/keypoints', '/camera_info', '/ground_truth/camera_pose']
BODY = ['left_shoulder', 'right_shoulder', 'left_elbow', 'right_elbow', 'left_wrist', 'right_wrist',
        'left_hip', 'right_hip', 'left_knee', 'right_knee', 'left_ankle', 'right_ankle']
BROKEN = (40, 41, 42)                # frames whose 3D message has 16 points


def _bag(path, broken=()):
    """The sample's keypoints, camera_info and camera pose, plus keypoints/world per frame."""
    from physguide_physics.camera import Camera
    gt = np.array([[[p.x, p.y, p.z] for p in m.positions] for _, m in decode_messages(SAMPLE, ['/ground_truth/motion'])])
    info = next(m for _, m in decode_messages(SAMPLE, ['/camera_info']))
    pose = next(m for _, m in decode_messages(SAMPLE, ['/ground_truth/camera_pose'])).pose
    q = pose.orientation
    cam = Camera(info.width, info.height, info.k[0], info.k[4], info.k[2], info.k[5],
                 quat_to_matrix(np.array([q.w, q.x, q.y, q.z])).T,
                 np.array([pose.position.x, pose.position.y, pose.position.z]))
    coco = np.empty((len(gt), 17, 3))
    coco[:, :5] = gt[:, [JOINTS.index('head')]]
    coco[:, 5:] = gt[:, [JOINTS.index(j) for j in BODY]]
    world = observe_3d(coco, cam, np.random.default_rng(0))
    kps = list(decode_messages(SAMPLE, ['/keypoints']))
    with BagWriter(path, 'mcap') as bag:
        for m in read_messages(SAMPLE, TOPICS):
            bag.add_topic(m.topic, m.msgtype)
        bag.add_topic('/keypoints/world', 'physguide_msgs/msg/Keypoints3D')
        for m in read_messages(SAMPLE, TOPICS):
            bag.write(m.topic, m.log_time_ns, m.data)
        for f, (raw, k) in enumerate(kps):
            w = world[f] if np.isfinite(world[f]).all() and len(k.x) == 17 else None
            header = Header(stamp=Time(sec=k.header.stamp.sec, nanosec=k.header.stamp.nanosec),
                            frame_id=k.header.frame_id)
            msg = world_to_keypoints3d_msg(header, w, person_id=k.person_id)
            if f in broken:
                msg.x, msg.y, msg.z, msg.confidence = ([0.0] * 16 for _ in range(4))
            bag.write('/keypoints/world', raw.log_time_ns, serialize_message(msg))
    return len(kps), int(sum(bool(np.isfinite(world[f]).all()) and len(k.x) == 17 for f, (_, k) in enumerate(kps)))


def _run(tmp_path, name, bag, world_keypoints=True, play_world=True, tracker=None):
    out = tmp_path / f'{name}_out'
    cfg = {'graph': {'name': name, 'stop_when_finished': ['bag_player'], 'drain_s': 2.0,
                     'nodes': [{'name': n, 'executable': n}
                               for n in ('bag_recorder', 'physics_tracker', 'motion_estimator', 'bag_player')]},
           'bag_recorder': {'ros__parameters': {'output': str(out), 'qos_depth': 1000, 'topics': ['motion/status']}},
           'physics_tracker': {'ros__parameters': {'body': str(SAMPLE_BODY), 'publish_tf': False, **(tracker or {})}},
           'motion_estimator': {'ros__parameters': {'body': str(SAMPLE_BODY), 'world_keypoints': world_keypoints}},
           'bag_player': {'ros__parameters': {
               'bag': str(bag), 'wait_for_subscribers': True,
               'topics': TOPICS + (['/keypoints/world'] if play_world else []),
               'wait_for_topics': ['/keypoints', '/camera_info', '/motion/status']
               + (['/keypoints/world'] if play_world and world_keypoints else [])}}}
    cfg['graph']['nodes'][2]['remappings'] = {'camera_pose': 'ground_truth/camera_pose'}
    path = tmp_path / f'{name}.yaml'
    path.write_text(yaml.safe_dump(cfg))
    res = physguide('run', '-c', str(path), timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]
    return res.stderr, Counter(m.reason for _, m in decode_messages(out, ['/motion/status']))


def _used(stderr: str, what: str = "frames estimated with the detector's 3D keypoints") -> int | None:
    for line in stderr.splitlines():
        if what in line:
            return int(line.split(']')[1].split()[0])
    return None


def test_the_fallback_commits_the_encoder_means_window_through_the_graph(tmp_path):
    """A tracker stricter than the default (fail_error 0.12 m) fails some of the sample walk's
    denoised windows; the tracker node declines those tentative commits, the estimator sends them
    again with the encoder mean's window, the tracker commits it where it tracks, and every frame
    still has its status."""
    frames, _ = _bag(tmp_path / 'bag')
    err, reasons = _run(tmp_path, 'fallback', tmp_path / 'bag', world_keypoints=False, tracker={'fail_error': 0.12})
    assert sum(reasons.values()) == frames, reasons
    fell = _used(err, "frames committed from the encoder mean's window")
    assert fell is not None and fell > 0, err[-3000:]


def test_3d_keypoints_are_used_through_the_graph(tmp_path):
    frames, with_3d = _bag(tmp_path / 'bag', BROKEN)
    err, reasons = _run(tmp_path, 'world', tmp_path / 'bag')
    assert sum(reasons.values()) == frames, reasons               # every frame has its status
    used = _used(err)
    assert used is not None, err[-3000:]
    assert with_3d - len(BROKEN) - 10 <= used <= with_3d - len(BROKEN), (used, with_3d)
    assert 'expected coco17 with 17' in err                        # the broken ones are logged
    assert reasons['ok'] >= 0.8 * frames, reasons


@pytest.mark.parametrize('world_keypoints, play_world', [(False, True), (True, False)])
def test_without_3d_keypoints_the_graph_estimates_from_2d(tmp_path, world_keypoints, play_world):
    frames, _ = _bag(tmp_path / 'bag')
    err, reasons = _run(tmp_path, 'plain', tmp_path / 'bag', world_keypoints, play_world)
    assert sum(reasons.values()) == frames, reasons
    assert _used(err) is None
    assert reasons['ok'] >= 0.8 * frames, reasons
