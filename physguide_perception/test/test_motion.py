"""Motion representation, observation features and the guidance condition (no ROS, no torch)."""

import numpy as np
import pytest

from physguide_physics.humanoid import BodyDims, build_humanoid
from physguide_physics.rotations import sixd_to_matrix
from physguide_physics.camera import Camera, look_at
from physguide_physics.synth import CameraSampler
from physguide_perception.features import FEATURE_DIM, VALID, observation_features
from physguide_perception.guidance import CONDITION_DIM, PRIOR, condition, reprojection_gradient
from physguide_perception.motion import (MOTION_DIM, Kinematics, MotionCodec, MotionError, body_tree,
                                         camera_from_info, camera_pose_from_parameters)


@pytest.fixture(scope='module')
def humanoid():
    return build_humanoid(BodyDims.standard(1.7))


def random_pose(humanoid, rng, n=20):
    """Random qpos inside every hinge range."""
    from physguide_physics.humanoid import hinges_of, tree_order
    lo = np.deg2rad([h[2] for b in tree_order()[1:] for h in hinges_of(b)])
    hi = np.deg2rad([h[3] for b in tree_order()[1:] for h in hinges_of(b)])
    q = np.zeros((n, 7 + len(lo)))
    q[:, :3] = rng.uniform([-1, -1, 0.8], [1, 1, 1.0], (n, 3))
    quat = rng.normal(size=(n, 4))
    q[:, 3:7] = quat / np.linalg.norm(quat, axis=1, keepdims=True)
    q[:, 7:] = rng.uniform(lo + 0.01, hi - 0.01, (n, len(lo)))
    return q


def test_codec_round_trip_over_full_ranges(humanoid):
    rng = np.random.default_rng(0)
    codec = MotionCodec(humanoid)
    cam = CameraSampler().sample(rng, np.array([0.0, 0.0, 1.0]))
    q = random_pose(humanoid, rng, 200)
    x = codec.encode(q, cam)
    assert x.shape == (200, MOTION_DIM)
    back = codec.decode(x, cam)
    # the same rotations come back (a shoulder's rotation can have two solutions inside its
    # ranges; either is the same pose), inside the ranges, root exact
    np.testing.assert_allclose(codec.encode(back, cam), x, atol=1e-6)
    np.testing.assert_allclose(back[:, :3], q[:, :3], atol=1e-9)
    # hips beyond 90 degrees of flexion come back through the decomposition's second solution
    hip = list(humanoid.hinges).index('left_hip_y')
    deep = np.abs(q[:, 7 + hip]) > np.pi / 2
    assert deep.any()
    np.testing.assert_allclose(back[deep, 7 + hip], q[deep, 7 + hip], atol=1e-6)
    same = np.minimum(np.abs(back[:, 3:7] - q[:, 3:7]).max(1), np.abs(back[:, 3:7] + q[:, 3:7]).max(1))
    assert same.max() < 1e-6
    assert np.allclose(x[:, -1], 1.7 / 1.75)


def test_decode_rejects_bad_shapes_and_clips_to_ranges(humanoid):
    codec = MotionCodec(humanoid)
    cam = CameraSampler().sample(np.random.default_rng(1), np.zeros(3))
    with pytest.raises(MotionError):
        codec.decode(np.zeros((3, MOTION_DIM - 1)), cam)
    with pytest.raises(MotionError):
        codec.encode(np.zeros((3, 5)), cam)
    x = codec.encode(humanoid.rest_qpos()[None], cam)
    # a knee rotation of 180 degrees about its axis is out of range: clipped to 160
    x[0, 9:135] = 0
    x[0, 9:135:6] = 1
    x[0, 13:135:6] = 1      # identity everywhere ...
    knee = list(codec.humanoid.hinges).index('left_knee_y')
    b = [i for i, body in enumerate(__import__('physguide_perception.motion', fromlist=['x']).HINGED_BODIES)
         if body == 'left_knee'][0]
    x[0, 9 + 6 * b:9 + 6 * b + 6] = [-1, 0, 0, 0, 1, 0]  # Ry(180)
    q = codec.decode(x, cam)
    assert q[0, 7 + knee] == pytest.approx(np.deg2rad(160))


def test_forward_kinematics_tables_match_mujoco(humanoid):
    rng = np.random.default_rng(2)
    codec = MotionCodec(humanoid)
    kin = Kinematics(humanoid)
    tree = body_tree(humanoid)
    cam = CameraSampler().sample(rng, np.zeros(3))
    q = random_pose(humanoid, rng, 5)
    joints, coco = kin(q)
    x = codec.encode(q, cam)
    for f in range(5):
        root_r = cam.rotation.T @ sixd_to_matrix(x[f, 3:9])
        local = sixd_to_matrix(x[f, 9:135].reshape(21, 6))
        rots, pos = [root_r], [q[f, :3]]
        for b in range(1, 22):
            p = tree['parents'][b]
            pos.append(pos[p] + rots[p] @ tree['offsets'][b])
            rots.append(rots[p] @ local[b - 1])
        js = np.array([pos[b] + rots[b] @ o for b, o in zip(tree['joint_body'], tree['joint_offset'])])
        cs = np.array([pos[b] + rots[b] @ o for b, o in zip(tree['coco_body'], tree['coco_offset'])])
        np.testing.assert_allclose(js, joints[f], atol=1e-9)
        np.testing.assert_allclose(cs, coco[f], atol=1e-9)


def test_camera_from_parameters_and_info():
    rot, pos = camera_pose_from_parameters(1.5, pitch_deg=10.0)
    np.testing.assert_allclose(rot @ rot.T, np.eye(3), atol=1e-12)
    # optical z looks along +x and 10 degrees down
    np.testing.assert_allclose(rot[2], [np.cos(np.deg2rad(10)), 0, -np.sin(np.deg2rad(10))], atol=1e-12)
    # optical x (image right) is world -y
    np.testing.assert_allclose(rot[0], [0, -1, 0], atol=1e-12)
    info = {'k': [500, 0, 320, 0, 510, 240, 0, 0, 1], 'width': 640, 'height': 480}
    cam = camera_from_info(info, rot, pos)
    assert (cam.fx, cam.fy, cam.cx, cam.cy) == (500, 510, 320, 240)
    uv, _ = cam.project(np.array([[5.0, 0.0, 1.5 - 5 * np.tan(np.deg2rad(10))]]))
    np.testing.assert_allclose(uv[0], [320, 240], atol=1e-9)
    with pytest.raises(MotionError):
        camera_from_info({'k': [0] * 9}, rot, pos)
    with pytest.raises(MotionError):
        camera_from_info({'k': [1, 2]}, rot, pos)


def _camera():
    rot = look_at(np.array([4.0, 0, 1.2]), np.array([0, 0, 1.0]))
    return Camera(640, 480, 500.0, 500.0, 320.0, 240.0, rot, np.array([4.0, 0, 1.2]))


def test_features_layout_and_missing_frames():
    cam = _camera()
    rng = np.random.default_rng(3)
    kp = np.zeros((3, 17, 3))
    kp[:, :, 0] = rng.uniform(280, 360, (3, 17))
    kp[:, :, 1] = rng.uniform(150, 400, (3, 17))
    kp[:, :, 2] = 0.9
    kp[1] = np.nan                      # dropped detection
    kp[2, :14, 2] = 0.0                 # only 3 keypoints: not usable
    feats, norm = observation_features(kp, cam)
    assert feats.shape == (3, FEATURE_DIM)
    assert feats[0, VALID] == 1 and not feats[1].any() and not feats[2].any()
    # box centre and size in normalized coordinates
    uv = (kp[0, :, :2] - [320, 240]) / 500.0
    centre = 0.5 * (uv.min(0) + uv.max(0))
    np.testing.assert_allclose(feats[0, 51:53], centre)
    np.testing.assert_allclose(feats[0, 53], np.log(1.2 * (uv.max(0) - uv.min(0)).max()))
    np.testing.assert_allclose(norm[0, :, :2], uv)
    assert (norm[1, :, 2] == 0).all()
    with pytest.raises(ValueError):
        observation_features(np.zeros((2, 16, 3)), cam)


def test_reprojection_gradient_matches_finite_differences():
    rng = np.random.default_rng(4)
    j = np.column_stack([rng.uniform(-0.5, 0.5, 17), rng.uniform(-0.8, 0.8, 17), rng.uniform(3, 5, 17)])[None]
    kp = np.column_stack([rng.uniform(-0.1, 0.1, 17), rng.uniform(-0.2, 0.2, 17), rng.uniform(0, 1, 17)])[None]

    def loss(jj):
        r = jj[..., :2] / jj[..., 2:3] - kp[..., :2]
        return float((kp[..., 2] * (r ** 2).sum(-1)).sum())
    g = reprojection_gradient(j, kp).reshape(17, 3)
    num = np.zeros((17, 3))
    for k in range(17):
        for a in range(3):
            d = np.zeros_like(j)
            d[0, k, a] = 1e-6
            num[k, a] = (loss(j + d) - loss(j - d)) / 2e-6
    expected = np.clip(num * j[0, :, 2:3] * 10.0, -5, 5)
    np.testing.assert_allclose(g, expected, rtol=1e-4, atol=1e-7)


def test_condition_zeroes_gradient_without_physics_and_on_failures():
    feats = np.ones((4, FEATURE_DIM))
    prior = np.full((4, PRIOR.stop - PRIOR.start), 2.0)
    grad = np.ones((4, 51))
    c = condition(feats, prior)
    assert c.shape == (4, CONDITION_DIM) and not c[:, PRIOR.stop:].any()
    assert (c[:, :FEATURE_DIM] == 1).all() and (c[:, PRIOR] == 2).all()
    c = condition(feats, prior, grad, np.array([True, False, True, False]))
    assert c[0, PRIOR.stop:].all() and not c[1, PRIOR.stop:].any()
    assert list(c[:, -1]) == [1, 0, 1, 0]
