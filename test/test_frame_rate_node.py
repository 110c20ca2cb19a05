"""60 fps keypoints through the real graph (`physguide run`, DDS, MuJoCo): every input frame gets
its status at its own stamp, the tracker commits at the networks' 30 Hz, and an integer is
accepted where a float parameter is declared."""

from collections import Counter

import numpy as np

from helpers import CONFIG, physguide

from physguide_bringup.bagio import BagWriter, decode_messages, typestore
from physguide_bringup.demo import SAMPLE, SAMPLE_BODY

TOPICS = {'/keypoints': 'physguide_msgs/msg/Keypoints2D', '/camera_info': 'sensor_msgs/msg/CameraInfo',
          '/ground_truth/camera_pose': 'geometry_msgs/msg/PoseStamped'}


def write_60fps_bag(out, frames: int = 90) -> list[int]:
    """The sample's first ``frames`` keypoint frames at 60 fps: each recorded frame and the midpoint
    between it and the next, 1/60 s apart. Returns the stamps (ns)."""
    store = typestore()
    msgs = {t: [m for _, m in decode_messages(SAMPLE, [t])][:frames] for t in TOPICS}
    t0 = msgs['/keypoints'][0].header.stamp.sec * 10**9 + msgs['/keypoints'][0].header.stamp.nanosec
    stamps = []
    with BagWriter(out, 'mcap') as bag:
        for topic, msgtype in TOPICS.items():
            bag.add_topic(topic, msgtype)
        for k in range(2 * (frames - 1)):
            ns = t0 + k * 1_000_000_000 // 60
            stamps.append(ns)
            f = k // 2
            for topic, msgtype in TOPICS.items():
                m = msgs[topic][f]
                if topic == '/keypoints' and k % 2:
                    nxt = msgs[topic][f + 1]
                    if len(m.x) == 17 and len(nxt.x) == 17:
                        m.x, m.y = (0.5 * (m.x + nxt.x)).astype(np.float32), (0.5 * (m.y + nxt.y)).astype(np.float32)
                        m.confidence = np.minimum(m.confidence, nxt.confidence).astype(np.float32)
                m.header.stamp.sec, m.header.stamp.nanosec = divmod(ns, 10**9)
                bag.write(topic, ns, store.serialize_cdr(m, msgtype))
    return stamps


def test_60_fps_keypoints_through_the_graph(tmp_path):
    stamps = write_60fps_bag(tmp_path / 'in60')
    out = tmp_path / 'out'
    res = physguide('run', '-c', str(CONFIG / 'demo.yaml'), '-p', f'bag_player.bag={tmp_path / "in60"}',
                    '-p', f'bag_recorder.output={out}', '-p', f'motion_estimator.body={SAMPLE_BODY}',
                    '-p', f'physics_tracker.body={SAMPLE_BODY}', '-p', 'physics_tracker.fps=30',   # an int
                    '-p', 'motion_estimator.rate=30', timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]
    ns = lambda m: m.header.stamp.sec * 10**9 + m.header.stamp.nanosec  # noqa: E731
    status = [ns(m) for _, m in decode_messages(out, ['/motion/status'])]
    reasons = Counter(m.reason for _, m in decode_messages(out, ['/motion/status']))
    assert sorted(status) == stamps                                   # one status per input, at its stamp
    assert reasons['ok'] >= 0.8 * len(stamps), reasons
    kinematic = [ns(m) for _, m in decode_messages(out, ['/motion/kinematic'])]
    assert set(kinematic) <= set(stamps) and len(kinematic) >= 0.9 * len(stamps)
    joints = sorted(ns(m) for _, m in decode_messages(out, ['/joint_states']))
    assert set(joints) <= set(stamps[::2])                            # the tracker at 30 Hz: every other input
    assert len(joints) >= 0.9 * len(stamps) / 2
