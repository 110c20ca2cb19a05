"""Synthetic observations: projection equals OpenCV's, the detector-error model is seeded and sane."""

import numpy as np
import pytest

from physguide_physics.synth import (CAMERA_KINDS, CameraSampler, DetectorErrorModel, UserCameraSampler,
                                    camera_sampler, look_at, observe)


def _person(frames=200, seed=0):
    rng = np.random.default_rng(seed)
    base = np.array([[0, 0, 1.7], [0.05, 0.03, 1.72], [0.05, -0.03, 1.72], [0, 0.08, 1.7], [0, -0.08, 1.7],
                     [0, 0.2, 1.45], [0, -0.2, 1.45], [0, 0.25, 1.15], [0, -0.25, 1.15], [0, 0.27, 0.9],
                     [0, -0.27, 0.9], [0, 0.1, 0.95], [0, -0.1, 0.95], [0, 0.1, 0.5], [0, -0.1, 0.5],
                     [0, 0.1, 0.08], [0, -0.1, 0.08]])
    t = np.arange(frames)[:, None, None] / 30.0
    return base[None] + np.concatenate([0.3 * np.sin(t), 0.1 * np.cos(t), 0 * t], -1) + \
        rng.normal(0, 0.002, (frames, 17, 3))


def test_projection_matches_opencv():
    cv2 = pytest.importorskip('cv2')
    rng = np.random.default_rng(3)
    cam = CameraSampler().sample(rng, np.array([0.2, -0.1, 1.0]))
    pts = _person(5).reshape(-1, 3)
    uv, depth = cam.project(pts)
    rvec, _ = cv2.Rodrigues(cam.rotation)
    ref, _ = cv2.projectPoints(pts, rvec, cam.translation, cam.K, np.zeros(5))
    np.testing.assert_allclose(uv, ref.reshape(-1, 2), atol=1e-6)
    assert np.all(depth > 1.0)


def test_sampled_cameras_respect_their_ranges():
    rng = np.random.default_rng(0)
    s = CameraSampler()
    pelvis = np.array([1.0, 2.0, 0.95])
    for _ in range(50):
        cam = s.sample(rng, pelvis)
        d = np.linalg.norm(cam.position[:2] - pelvis[:2])
        assert 2.0 <= d <= 8.0 and 0.5 <= cam.position[2] <= 2.0
        fov = np.rad2deg(2 * np.arctan(cam.width / (2 * cam.fx)))
        assert 45 - 1e-6 <= fov <= 75 + 1e-6
        uv, z = cam.project(pelvis)
        assert abs(uv[0] - cam.cx) < 0.05 * cam.width and z > 0   # aimed at the person
        np.testing.assert_allclose(cam.rotation @ cam.rotation.T, np.eye(3), atol=1e-9)


def test_user_cameras_cover_what_users_film_with():
    """Portrait and landscape, 480p to 4K, 20 to 90 degrees, 0.3 to 4 m high, looking down up to
    45 degrees, every viewpoint kind; the person framed and in front of the camera."""
    rng = np.random.default_rng(0)
    s = UserCameraSampler()
    pelvis = np.array([1.0, 2.0, 0.95])
    kinds, sizes, fovs, heights, downs, portrait = set(), set(), [], [], [], 0
    for _ in range(3000):
        kind = s.sample_kind(rng)
        cam = s.sample(rng, pelvis, person_height=1.75, kind=kind)
        kinds.add(kind)
        sizes.add((max(cam.width, cam.height), min(cam.width, cam.height)))
        portrait += cam.height > cam.width
        fovs.append(np.rad2deg(2 * np.arctan(cam.width / (2 * cam.fx))))
        lo, hi = CAMERA_KINDS[kind]['height']
        assert lo <= cam.position[2] <= hi
        heights.append(cam.position[2])
        downs.append(np.rad2deg(np.arcsin(-cam.rotation[2, 2])))        # optical z below the horizon
        uv, z = cam.project(pelvis)
        assert z > 0.5 and 0 <= uv[0] < cam.width and 0 <= uv[1] < cam.height   # the pelvis in view
        np.testing.assert_allclose(cam.rotation @ cam.rotation.T, np.eye(3), atol=1e-9)
    assert kinds == set(CAMERA_KINDS)
    assert sizes == {(640, 480), (1280, 720), (1920, 1080), (3840, 2160)}
    assert 0.25 < portrait / 3000 < 0.45
    assert min(fovs) < 22 and max(fovs) > 88 and min(fovs) >= 20 - 1e-6 and max(fovs) <= 90 + 1e-6
    assert min(heights) < 0.35 and max(heights) > 3.9
    assert max(downs) > 40 and np.mean(np.array(downs) > 15) > 0.1       # elevated views look down
    assert max(downs) <= 45 + 12                                          # 45 onto the pelvis + extra pitch
    # one kind only, and the names
    assert {camera_sampler('elevated').sample(rng, pelvis).position[2] >= 2.2 for _ in range(20)} == {True}
    assert isinstance(camera_sampler('classic'), CameraSampler)
    with pytest.raises(ValueError, match='tripod'):
        camera_sampler('drone')
    with pytest.raises(ValueError):
        UserCameraSampler(kinds=('drone',))


def test_look_at_optical_convention():
    rot = look_at(np.array([0.0, 0, 1]), np.array([5.0, 0, 1]))
    np.testing.assert_allclose(rot[2], [1, 0, 0], atol=1e-12)     # optical z forward
    np.testing.assert_allclose(rot[1], [0, 0, -1], atol=1e-12)    # optical y down


def test_detector_model_is_seeded_and_confidence_tracks_error():
    cam = CameraSampler().sample(np.random.default_rng(1), np.array([0, 0, 1.0]), heading=0.0)
    pts = _person(400)
    a = observe(pts, cam, np.random.default_rng(7))
    b = observe(pts, cam, np.random.default_rng(7))
    np.testing.assert_array_equal(np.nan_to_num(a.keypoints), np.nan_to_num(b.keypoints))
    ok = ~a.dropped
    err = np.linalg.norm(a.keypoints[ok, :, :2] - a.truth_2d[ok], axis=-1).ravel()
    conf = a.keypoints[ok, :, 2].ravel()
    inside = conf > 0
    # rank correlation of confidence and error is clearly negative
    r_conf = np.argsort(np.argsort(conf[inside]))
    r_err = np.argsort(np.argsort(err[inside]))
    assert np.corrcoef(r_conf, r_err)[0, 1] < -0.3
    assert 0 < a.dropped.sum() < 0.05 * len(pts)
    assert np.all(np.isnan(a.keypoints[a.dropped]))


def test_error_rates_follow_their_parameters():
    cam = CameraSampler().sample(np.random.default_rng(2), np.array([0, 0, 1.0]), heading=0.0)
    pts = _person(300)
    clean = observe(pts, cam, np.random.default_rng(0),
                    DetectorErrorModel(noise=0.0, outlier_rate=0, swap_rate=0, occluder_rate=0, drop_rate=0))
    assert not clean.dropped.any()
    np.testing.assert_allclose(clean.keypoints[..., :2], clean.truth_2d, atol=1e-9)
    swapped = observe(pts, cam, np.random.default_rng(0),
                      DetectorErrorModel(noise=0.0, outlier_rate=0, swap_rate=1.0, occluder_rate=0, drop_rate=0))
    moved = np.linalg.norm(swapped.keypoints[..., :2] - swapped.truth_2d, axis=-1) > 1.0
    assert moved.sum(axis=1).min() >= 2          # every frame swapped one pair


def test_detector_3d_keypoints_are_hip_centred_in_camera_axes_and_err_like_a_detector():
    from physguide_physics import metrics
    from physguide_physics.synth import Landmark3DErrorModel, observe_3d
    cam = CameraSampler().sample(np.random.default_rng(3), np.array([0, 0, 1.0]), heading=0.0)
    pts = _person(600)
    truth = cam.to_camera(pts)
    truth -= 0.5 * (truth[:, 11] + truth[:, 12])[:, None]
    exact = observe_3d(pts, cam, np.random.default_rng(0),
                       Landmark3DErrorModel(scale_sd=0, rotation_deg=0, lateral=0, depth=0, jitter_lateral=0,
                                            jitter_depth=0, flip_rate=0, drop_rate=0))
    np.testing.assert_allclose(exact[..., :3], truth, atol=1e-9)       # camera axes, origin between the hips
    a = observe_3d(pts, cam, np.random.default_rng(5))
    b = observe_3d(pts, cam, np.random.default_rng(5))
    np.testing.assert_array_equal(np.nan_to_num(a), np.nan_to_num(b))  # seeded
    dropped = np.isnan(a).all(axis=(1, 2))
    assert 0 < dropped.sum() < 0.12 * len(pts)
    ok = ~dropped
    assert np.all((a[ok, :, 3] >= 0.5) & (a[ok, :, 3] <= 1.0))
    np.testing.assert_allclose(0.5 * (a[ok, 11, :3] + a[ok, 12, :3]), 0.0, atol=1e-9)
    # about as wrong as a single-image 3D detector on real video (PA-MPJPE 100 to 120 mm there)
    pa = metrics.pa_mpjpe(a[ok][:, 5:, :3], truth[ok][:, 5:])
    assert 50.0 < pa < 160.0, pa
    # depth is what one image tells least
    err = np.abs(a[ok, :, :3] - truth[ok])
    assert err[..., 2].mean() > 1.5 * err[..., :2].mean()
    # the error is a slowly wandering bias, not white noise: neighbouring frames err alike
    e = (a[ok, :, :3] - truth[ok])[:, 9, 2]
    assert np.corrcoef(e[1:], e[:-1])[0, 1] > 0.7
