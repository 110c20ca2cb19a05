"""Blending the detector's 3D keypoints into a pose (physguide_perception.fusion; ROS-free, real
mujoco kinematics of the sample walk's humanoid)."""

import numpy as np
import pytest

from physguide_perception.fusion import BODY, HIPS, FusionConfig, LandmarkFusion, fit_root_to_keypoints, fuse_landmarks
from physguide_perception.motion import Kinematics

from walk_sample import load_sample_walk, load_sample_walk_qpos


@pytest.fixture(scope='module')
def walk():
    _, _, cam, hum = load_sample_walk()
    kin = Kinematics(hum)
    return load_sample_walk_qpos(hum), cam, kin


def _rel_cam(kin, cam, q):
    """Body keypoints relative to the hips' midpoint, camera axes."""
    _, coco = kin(np.atleast_2d(q))
    rel = coco - 0.5 * (coco[:, HIPS[0]] + coco[:, HIPS[1]])[:, None]
    return rel @ cam.rotation.T


def _landmarks(rel):
    return np.concatenate([rel, np.ones(rel.shape[:-1] + (1,))], axis=-1)


def test_weight_one_moves_the_pose_onto_the_3d_keypoints(walk):
    """The estimate is one pose of the walk, the 3D keypoints are those of a pose 20 frames later:
    with weight 1 the fused pose's body keypoints land on them (relative to the hips), the hips'
    midpoint stays where the estimate had it across the floor, the lower ankle keeps its height,
    and the hinges stay inside their ranges."""
    q, cam, kin = walk
    est, truth = q[10], q[30]
    target = _rel_cam(kin, cam, truth)[0]
    before = np.linalg.norm(_rel_cam(kin, cam, est)[0][BODY] - target[BODY], axis=-1).mean()
    fused = LandmarkFusion(kin, FusionConfig(weight=1.0, depth_weight=1.0, iterations=6)).frame(
        est, _landmarks(target), cam)
    after = np.linalg.norm(_rel_cam(kin, cam, fused)[0][BODY] - target[BODY], axis=-1).mean()
    print(f'body keypoints from the 3D ones: {1000 * before:.1f} mm before, {1000 * after:.1f} mm after')
    assert before > 0.03 and after < 0.25 * before
    _, c0 = kin(est[None])
    _, c1 = kin(fused[None])
    np.testing.assert_allclose(c1[0, list(HIPS)].mean(0)[:2], c0[0, list(HIPS)].mean(0)[:2], atol=1e-9)
    np.testing.assert_allclose(c1[0, [15, 16], 2].min(), c0[0, [15, 16], 2].min(), atol=1e-9)
    m = kin.model
    hinge = np.flatnonzero(m.jnt_limited.astype(bool) & (m.jnt_type == 3))
    adr = m.jnt_qposadr[hinge]
    assert np.all(fused[adr] >= m.jnt_range[hinge, 0] - 1e-9) and np.all(fused[adr] <= m.jnt_range[hinge, 1] + 1e-9)
    assert np.isclose(np.linalg.norm(fused[3:7]), 1.0)


def test_weight_half_lands_between_and_zero_or_missing_keeps_the_pose(walk):
    q, cam, kin = walk
    est, other = q[40:44], q[60:64]
    ours, theirs = _rel_cam(kin, cam, est), _rel_cam(kin, cam, other)
    lm = _landmarks(theirs)
    lm[1] = np.nan                                     # a frame without 3D
    lm[2, BODY[:7]] = np.nan                           # a frame with too few body keypoints
    # orientation 'blend': each keypoint's target is the midpoint, orientation included
    half = fuse_landmarks(est, lm, cam, kin,
                          FusionConfig(weight=0.5, depth_weight=0.5, iterations=6, orientation='blend'))
    np.testing.assert_array_equal(half[[1, 2]], est[[1, 2]])
    got = _rel_cam(kin, cam, half)
    for f in (0, 3):
        mid = 0.5 * (ours[f] + theirs[f])
        to_mid = np.linalg.norm(got[f][BODY] - mid[BODY], axis=-1).mean()
        apart = np.linalg.norm(ours[f][BODY] - theirs[f][BODY], axis=-1).mean()
        assert to_mid < 0.3 * 0.5 * apart, (f, to_mid, apart)
    np.testing.assert_array_equal(fuse_landmarks(est, _landmarks(theirs), cam, kin, FusionConfig(weight=0.0)), est)
    np.testing.assert_array_equal(fuse_landmarks(est, None, cam, kin), est)


def test_the_depth_weight_is_the_share_along_the_optical_axis(walk):
    """weight 1 across the image and 0 along the optical axis: the body keypoints go to the 3D
    keypoints' x and y (camera axes, relative to the hips) and keep the estimate's depth."""
    q, cam, kin = walk
    est, other = q[10], q[30]
    ours, theirs = _rel_cam(kin, cam, est)[0][BODY], _rel_cam(kin, cam, other)[0]
    fused = LandmarkFusion(kin, FusionConfig(weight=1.0, depth_weight=0.0, iterations=6, orientation='blend')).frame(
        est, _landmarks(theirs), cam)
    got = _rel_cam(kin, cam, fused)[0][BODY]
    lateral_before = np.linalg.norm(ours[:, :2] - theirs[BODY, :2], axis=-1).mean()
    lateral_after = np.linalg.norm(got[:, :2] - theirs[BODY, :2], axis=-1).mean()
    depth_moved = np.abs(got[:, 2] - ours[:, 2]).mean()
    depth_apart = np.abs(theirs[BODY, 2] - ours[:, 2]).mean()
    print(f'lateral {1000 * lateral_before:.1f} -> {1000 * lateral_after:.1f} mm; depth moved {1000 * depth_moved:.1f} '
          f'of {1000 * depth_apart:.1f} mm')
    assert lateral_after < 0.4 * lateral_before
    assert depth_moved < 0.4 * depth_apart
    full = LandmarkFusion(kin, FusionConfig(weight=1.0, depth_weight=1.0, iterations=6, orientation='blend')).frame(
        est, _landmarks(theirs), cam)
    assert np.abs(_rel_cam(kin, cam, full)[0][BODY, 2] - ours[:, 2]).mean() > 2 * depth_moved
    with pytest.raises(ValueError, match='depth weight'):
        FusionConfig(depth_weight=1.2).validate()


def test_the_root_moves_across_the_floor_onto_the_detections(walk):
    """Poses put 0.76 m off their true place across the floor come back onto it from exact
    detections (their own projections), their height untouched; frames with too few keypoints
    stay where they were."""
    q, cam, kin = walk
    true = q[:12]
    _, coco = kin(true)
    uv, _ = cam.project(coco.reshape(-1, 3))
    kp = np.concatenate([cam.normalize(uv.reshape(len(true), 17, 2)), np.ones((len(true), 17, 1))], axis=-1)
    kp[5, :10, 2] = 0.0                                # 7 keypoints left: too few
    off = true.copy()
    off[:, 0] += 0.7
    off[:, 1] -= 0.3
    fit = fit_root_to_keypoints(off, kp, cam, kin)
    others = [f for f in range(len(true)) if f != 5]
    np.testing.assert_allclose(fit[others, :3], true[others, :3], atol=1e-6)
    np.testing.assert_array_equal(fit[5], off[5])
    np.testing.assert_array_equal(fit[:, 2:], off[:, 2:])          # height, orientation and hinges kept


def test_fusion_config_is_checked():
    with pytest.raises(ValueError):
        FusionConfig(weight=1.5).validate()
    with pytest.raises(ValueError):
        FusionConfig(iterations=0).validate()


def test_aligned_the_blend_keeps_the_estimates_orientation_and_moves_the_articulation(walk):
    """3D keypoints of the same pose leaning 25 degrees (rotated about the camera's x axis): the
    plain blend leans the fused pose with them; aligned first (``orientation='ours'``), the pose stays as it
    was. 3D keypoints of another pose, leaning too: aligned, the fused pose takes that pose's
    articulation (its keypoints nearer the other pose's, up to a rotation) without the lean; with
    the orientation apart at weight 0.5 it leans half as far as the 3D keypoints."""
    q, cam, kin = walk
    est, other = q[10], q[30]
    a = np.radians(25.0)
    lean = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
    ours = _rel_cam(kin, cam, est)[0]

    def torso_tilt(pose):
        rel = _rel_cam(kin, cam, pose)[0]
        up = 0.5 * (rel[5] + rel[6])
        ref = 0.5 * (ours[5] + ours[6])
        return np.degrees(np.arccos(up @ ref / np.linalg.norm(up) / np.linalg.norm(ref)))
    leaning = _landmarks(ours @ lean.T)
    plain = LandmarkFusion(kin, FusionConfig(weight=1.0, depth_weight=1.0, iterations=6)).frame(est, leaning, cam)
    aligned = LandmarkFusion(kin, FusionConfig(weight=1.0, depth_weight=1.0, iterations=6, orientation='ours')).frame(
        est, leaning, cam)
    assert torso_tilt(plain) > 15.0
    assert torso_tilt(aligned) < 1.0
    np.testing.assert_allclose(aligned, est, atol=1e-6)
    # another pose, leaning: its articulation comes, its lean does not
    theirs = _rel_cam(kin, cam, other)[0]
    fused = LandmarkFusion(kin, FusionConfig(weight=1.0, depth_weight=1.0, iterations=6, orientation='ours')).frame(
        est, _landmarks(theirs @ lean.T), cam)
    from physguide_physics.metrics import pa_mpjpe
    before = pa_mpjpe(ours[None, BODY], theirs[None, BODY])
    after = pa_mpjpe(_rel_cam(kin, cam, fused)[:, BODY], theirs[None, BODY])
    assert after < 0.5 * before
    assert torso_tilt(fused) < 0.5 * torso_tilt(plain)
    half = LandmarkFusion(kin, FusionConfig(weight=0.5, depth_weight=0.5, iterations=6, orientation='apart')).frame(
        est, leaning, cam)
    assert abs(torso_tilt(half) - 12.5) < 1.0
    _, c0 = kin(est[None])
    _, c1 = kin(half[None])
    np.testing.assert_allclose(c1[0, list(HIPS)].mean(0)[:2], c0[0, list(HIPS)].mean(0)[:2], atol=1e-9)
    with pytest.raises(ValueError, match='orientation'):
        FusionConfig(orientation='sideways').validate()
