"""`physguide demo` end to end on the shipped sample (no data set needed): the whole graph over
DDS, one joint_states message per input frame with the input's stamp, no NaN, contacts in stance,
and the pictures written."""

import math
import re

import numpy as np

from helpers import physguide

from physguide_bringup.bagio import read_messages, typestore
from physguide_bringup.demo import SAMPLE


def test_demo_runs_the_whole_graph(tmp_path):
    res = physguide('demo', '--out', str(tmp_path), timeout=600)
    assert res.returncode == 0, res.stdout + res.stderr
    assert 'every input frame accounted for: yes' in res.stdout
    store = typestore()

    def load(bag, topic):
        return [store.deserialize_cdr(m.data, m.msgtype) for m in read_messages(bag, [topic])]
    stamp = lambda m: (m.header.stamp.sec, m.header.stamp.nanosec)   # noqa: E731
    inputs = load(SAMPLE, '/keypoints')
    joints = load(tmp_path / 'outputs', '/joint_states')
    contacts = load(tmp_path / 'outputs', '/contacts')
    assert len(inputs) == 129
    assert [stamp(m) for m in joints] == [stamp(m) for m in inputs]
    assert all(math.isfinite(v) for m in joints for v in m.position)
    feet = {'left_ankle', 'right_ankle', 'left_foot', 'right_foot'}
    stance = [any(c.in_contact and c.body_name in feet for c in ca.contacts) for ca in contacts]
    assert np.mean(stance) > 0.8                           # a walk: a foot is on the floor
    for name in ('overlay.mp4', 'humanoid.mp4', 'humanoid.png', 'contacts_and_error.png'):
        assert (tmp_path / name).stat().st_size > 10_000, name
    success = float(re.search(r'tracking success ([0-9.]+) %', res.stdout).group(1))
    assert 0.0 <= success <= 100.0
    # the pictures show the contacts the tracker reports (its foot bodies, heel or toes)
    drawn, simulated = map(int, re.search(r'a foot contact drawn in (\d+) of (\d+) frames', res.stdout).groups())
    assert drawn >= 0.8 * simulated > 0
    import cv2
    png = cv2.imread(str(tmp_path / 'humanoid.png'))
    circles = (png[..., 2] > 200) & (png[..., 1] < 40) & (png[..., 0] < 40)   # the red contact circles
    assert circles.sum() > 100


def test_the_reprojection_of_the_simulated_body_against_the_detections():
    """demo._reprojection (the `physguide video` summary line): zero for keypoints that are the
    body's own projection, the shift for shifted ones, the size ratio for a body drawn larger, and
    NaN without confident eyes and ankles."""
    from physguide_bringup.demo import _reprojection
    from physguide_perception.motion import Kinematics, camera_pose_from_parameters
    from physguide_physics.camera import Camera
    from physguide_physics.humanoid import BodyDims, build_humanoid
    hum = build_humanoid(BodyDims.standard(1.75))
    _, coco = Kinematics(hum)(hum.rest_qpos()[None])
    rot, _ = camera_pose_from_parameters(1.2)       # looking along world +x, at the body 4 m ahead
    cam = Camera(width=640, height=480, fx=800.0, fy=800.0, cx=320.0, cy=240.0, rotation=rot,
                 position=np.array([-4.0, 0.0, 1.2]))
    uv, _ = cam.project(coco[0])
    kp = np.column_stack([uv, np.ones(17)])
    err, ratio = _reprojection(cam, coco[0], kp)
    assert err < 1e-9 and abs(ratio - 1.0) < 1e-9
    height = kp[[15, 16], 1].mean() - kp[[1, 2], 1].mean()
    shifted = kp.copy()
    shifted[:, 1] += 0.1 * height
    assert abs(_reprojection(cam, coco[0], shifted)[0] - 0.1) < 1e-9
    small = kp.copy()
    small[:, :2] = kp[:, :2].mean(0) + 0.8 * (kp[:, :2] - kp[:, :2].mean(0))    # the person smaller in the image
    assert abs(_reprojection(cam, coco[0], small)[1] - 1.25) < 1e-9
    blind = kp.copy()
    blind[15, 2] = 0.1
    assert np.isnan(_reprojection(cam, coco[0], blind)[0])


def test_legs_swapped_against_the_detections():
    """demo._legs_swapped (the `physguide video` summary line): detections with the legs' sides
    exchanged are a swap, the body's own projection and legs too close to tell apart are not, and
    unconfident ankles are not checked."""
    from physguide_bringup.demo import _legs_swapped
    from physguide_perception.motion import Kinematics, camera_pose_from_parameters
    from physguide_physics.camera import Camera
    from physguide_physics.humanoid import BodyDims, build_humanoid
    hum = build_humanoid(BodyDims.standard(1.75))
    q = hum.rest_qpos()
    _, coco = Kinematics(hum)(q[None])
    rot, _ = camera_pose_from_parameters(1.2)       # facing the body from 4 m: its legs side by side
    cam = Camera(width=640, height=480, fx=800.0, fy=800.0, cx=320.0, cy=240.0, rotation=rot,
                 position=np.array([-4.0, 0.0, 1.2]))
    uv, _ = cam.project(coco[0])
    kp = np.column_stack([uv, np.ones(17)])
    assert _legs_swapped(cam, coco[0], kp) is False
    crossed = kp.copy()
    crossed[[13, 14, 15, 16]] = kp[[14, 13, 16, 15]]
    assert _legs_swapped(cam, coco[0], crossed) is True
    # seen from the side the legs overlap in the image: exchanging them is no evidence either way
    side = Camera(width=640, height=480, fx=800.0, fy=800.0, cx=320.0, cy=240.0,
                  rotation=camera_pose_from_parameters(1.2, yaw_deg=90.0)[0], position=np.array([0.0, -4.0, 1.2]))
    uv, depth = side.project(coco[0])
    assert (depth > 0).all() and np.ptp(uv[:, 0]) < 0.5 * np.ptp(uv[:, 1])
    kp_side = np.column_stack([uv, np.ones(17)])
    kp_side[[13, 14, 15, 16]] = kp_side[[14, 13, 16, 15]]
    assert _legs_swapped(side, coco[0], kp_side) is False
    blind = crossed.copy()
    blind[16, 2] = 0.1
    assert _legs_swapped(cam, coco[0], blind) is None
