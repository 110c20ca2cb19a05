"""`physguide video`: a video file through the real graph (detector, estimator, tracker, recorder)
to the recorded outputs, the BVH, the overlay video, the rendering and the plot."""

from collections import Counter

import cv2
import pytest

from helpers import physguide

from physguide_bringup.bagio import decode_messages
from physguide_bringup.bench_graph import person_video
from physguide_physics.datadir import default_data_dir

SHARED_CLIP = default_data_dir() / 'video' / 'sports2d_demo' / 'demo.mp4' if default_data_dir() else None


def _frames(path) -> tuple[int, int, int]:
    cap = cv2.VideoCapture(str(path))
    n = 0
    while cap.read()[0]:
        n += 1
    w, h = int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
    cap.release()
    return n, w, h


def _check_outputs(out, n):
    for name in ('motion.bvh', 'overlay.mp4', 'humanoid.mp4', 'humanoid.png', 'contacts_and_error.png', 'graph.log'):
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    assert not (out / 'input_bag').exists()                       # removed without --keep-bag
    detector = {m.header.stamp.nanosec + 10**9 * m.header.stamp.sec: m.reason
                for _, m in decode_messages(out / 'outputs', ['/keypoints/detector_status'])}
    assert len(detector) == n                                     # every image answered once
    kp = [m for _, m in decode_messages(out / 'outputs', ['/keypoints'])]
    est = [m for _, m in decode_messages(out / 'outputs', ['/motion/status'])]
    assert len(est) == len(kp) == sum(r != 'dropped' for r in detector.values())
    frames = sum(1 for line in (out / 'motion.bvh').read_text().splitlines()[1:] if line[:1].isdigit() or
                 line[:1] == '-')
    joints = sum(1 for _ in decode_messages(out / 'outputs', ['/joint_states']))
    assert frames == joints > 0
    return Counter(detector.values()), Counter(m.reason for m in est)


def test_video_command_on_a_generated_video(tmp_path):
    video = person_video(tmp_path / 'person.avi', frames=40)
    out = tmp_path / 'out'
    res = physguide('video', str(video), '-o', str(out), '--no-progress', '--height', '1.7', timeout=400)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    assert 'every frame accounted for: yes' in res.stdout
    assert '40 frames in' in res.stdout
    detector, est = _check_outputs(out, 40)
    assert detector['dropped'] == 0 and detector['ok'] >= 30, detector      # paced playback drops nothing
    n, w, h = _frames(out / 'overlay.mp4')
    assert (n, w, h) == (40, 640, 480)                              # every frame drawn, at the video's size


def test_video_command_following_the_largest_person(tmp_path):
    """follow=largest: the detector looks for everybody, chooses, then follows that person's box."""
    video = person_video(tmp_path / 'person.avi', frames=20)
    out = tmp_path / 'out'
    res = physguide('video', str(video), '-o', str(out), '--no-progress', '-p', 'keypoint_detector.follow=largest',
                    timeout=400)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    detector, est = _check_outputs(out, 20)
    assert detector['ok'] >= 15 and detector['person_switched'] == 0, detector
    kp = [m for _, m in decode_messages(out / 'outputs', ['/keypoints']) if len(m.x) == 17]
    assert kp and all(80 < float(max(m.x)) and float(min(m.x)) >= 0 for m in kp)     # whole-image pixels


def test_video_command_refuses_bad_inputs(tmp_path):
    res = physguide('video', str(tmp_path / 'missing.mp4'), '-o', str(tmp_path / 'o'), timeout=60)
    assert res.returncode == 1 and 'no such video file' in res.stdout
    video = person_video(tmp_path / 'p.avi', frames=2)
    bad = tmp_path / 'pose.yaml'
    bad.write_text('rotation: [1, 2]\ntranslation: [0, 0, 1]\n')
    res = physguide('video', str(video), '-o', str(tmp_path / 'o'), '--camera-pose', str(bad), timeout=60)
    assert res.returncode == 1 and '--camera-pose' in res.stdout and 'not 2' in res.stdout
    bad.write_text('pitch_deg: 10\n')
    res = physguide('video', str(video), '-o', str(tmp_path / 'o'), '--camera-pose', str(bad), timeout=60)
    assert res.returncode == 1 and 'give height' in res.stdout
    res = physguide('video', str(video), '--height', '1.7', '--body', 'x.json', timeout=60)
    assert res.returncode == 2 and 'not allowed with' in res.stderr


@pytest.mark.skipif(SHARED_CLIP is None or not SHARED_CLIP.is_file(), reason='the shared sports2d clip is not here')
def test_video_command_on_the_real_outdoor_clip(tmp_path):
    """The first 2 s of the real clip (the man on the box doing jumping jacks), no camera pose
    given: the camera is estimated from his feet and most frames are tracked."""
    out = tmp_path / 'out'
    res = physguide('video', str(SHARED_CLIP), '-o', str(out), '--no-progress', '--max-frames', '60', timeout=600)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    assert 'camera from the feet over' in res.stdout
    detector, est = _check_outputs(out, 60)
    assert est['ok'] >= 45, est                                    # measured 53 of 60
    pose = [m for _, m in decode_messages(out / 'outputs', ['/motion/camera_pose'])]
    assert len(pose) == 1 and 1.0 < pose[0].pose.position.z < 3.0
