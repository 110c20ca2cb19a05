"""Synthetic observations: projection equals OpenCV's, the detector-error model is seeded and sane."""

import numpy as np
import pytest

from physguide_physics.synth import CameraSampler, DetectorErrorModel, look_at, observe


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
