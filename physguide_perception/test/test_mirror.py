"""The mirror image of a window (physguide_perception.mirror; ROS-free, real mujoco kinematics of
the sample walk's humanoid, the shipped networks): the reflected motion is the reflected body, the
reflected observations are what a camera would see of it, and the estimator's mirror averaging
answers the mirror image with the mirror of its answer."""

from dataclasses import replace

import numpy as np
import pytest

from physguide_perception.features import observation_features
from physguide_perception.guidance import reprojection_gradient
from physguide_perception.mirror import (COCO_MIRROR, mirror_features, mirror_gradient, mirror_keypoints_3d,
                                         mirror_motion)
from physguide_perception.motion import Kinematics, MotionCodec

from walk_sample import load_sample_walk, load_sample_walk_qpos

REFLECT = np.array([-1.0, 1.0, 1.0])      # the camera's x axis


@pytest.fixture(scope='module')
def walk():
    kps, _, cam, hum = load_sample_walk()
    return kps, cam, hum, load_sample_walk_qpos(hum)


def _camera_sites(kin, q, cam):
    _, coco = kin(q)
    return cam.to_camera(coco.reshape(-1, 3)).reshape(coco.shape)


def test_the_mirror_twin_of_a_pose_is_its_reflection(walk):
    """The walk encoded, reflected and decoded: every COCO site in the camera frame is its twin's
    reflected (x negated, left and right swapped) to a micrometre; reflecting twice is the identity."""
    _, cam, hum, q = walk
    kin, codec = Kinematics(hum), MotionCodec(hum)
    x = codec.encode(q, cam)
    twin = mirror_motion(x)
    np.testing.assert_allclose(mirror_motion(twin), x, atol=1e-12)
    got = _camera_sites(kin, codec.decode(twin, cam), cam)
    want = _camera_sites(kin, q, cam)[:, COCO_MIRROR] * REFLECT
    err = np.abs(got - want).max()
    print(f'{len(q)} frames: largest difference {1e3 * err:.2e} mm; the walk and its twin differ by up to '
          f'{1e3 * np.abs(got - _camera_sites(kin, q, cam)).max():.0f} mm')
    assert err < 1e-6
    assert np.abs(got - _camera_sites(kin, q, cam)).max() > 0.1      # the twin is another pose


def test_the_mirror_images_observations_are_the_reflected_bodys(walk):
    """The walk's COCO sites seen by its camera, then the reflected body's sites seen by it: the
    features, the detector's 3D keypoints and the reprojection gradient of the reflected body are
    the reflected ones of the walk's."""
    _, cam, hum, q = walk
    kin = Kinematics(hum)
    sites = _camera_sites(kin, q, cam)
    twin = sites[:, COCO_MIRROR] * REFLECT

    def pixels(p):                           # camera-frame points -> (F, 17, 3) pixels with confidence
        uv, _ = cam.project(cam.to_world(p))
        return np.concatenate([uv, np.full(uv.shape[:-1] + (1,), 0.9)], -1)

    feats, norm = observation_features(pixels(sites), cam, 1.0)
    feats_twin, norm_twin = observation_features(pixels(twin), cam, 1.0)
    np.testing.assert_allclose(mirror_features(feats), feats_twin, atol=1e-9)
    np.testing.assert_allclose(mirror_features(mirror_features(feats)), feats, atol=1e-12)
    hips = 0.5 * (sites[:, 11] + sites[:, 12])[:, None]
    lm = np.concatenate([sites - hips, np.full(sites.shape[:2] + (1,), 0.8)], -1)
    lm[3, 5] = np.nan                                    # a missing keypoint moves with its twin
    lm_twin = mirror_keypoints_3d(lm)
    np.testing.assert_allclose(lm_twin[..., :3][~np.isnan(lm_twin[..., 0])],
                               ((twin - 0.5 * (twin[:, 11] + twin[:, 12])[:, None]))[~np.isnan(lm_twin[..., 0])],
                               atol=1e-12)
    assert np.isnan(lm_twin[3, 6]).all()
    assert mirror_keypoints_3d(None) is None
    shifted = sites + np.array([0.02, -0.01, 0.05])      # a tracked body off its detections
    np.testing.assert_allclose(mirror_gradient(reprojection_gradient(shifted, norm)),
                               reprojection_gradient(shifted[:, COCO_MIRROR] * REFLECT, norm_twin), atol=1e-12)


@pytest.mark.parametrize('mirror, steps', [('encoder', 0), ('all', 5)])
def test_mirror_averaging_answers_the_mirror_image_with_the_mirrored_answer(walk, mirror, steps):
    """The shipped networks on the sample walk's detections and on their mirror image (pixels
    reflected about the principal point), kinematic (no physics), from the encoder's mean (no
    noise drawn), not grounded (the camera is rolled 3 degrees, so its mirror plane is not vertical
    and the floor is not the reflected floor): with mirror averaging the estimate of the mirror
    image is the reflected estimate of the walk (within float32 network arithmetic), which one
    network pass alone is not."""
    from physguide_perception.runtime import MotionModels
    from physguide_perception.sampling import EstimatorConfig, SamplerConfig, SlidingWindowEstimator
    kps, cam, hum, _ = walk
    kin = Kinematics(hum)
    models = MotionModels()
    twin_kps = kps[:, COCO_MIRROR].copy()
    twin_kps[..., 0] = 2 * cam.cx - twin_kps[..., 0]

    def estimate(points, mode):
        cfg = EstimatorConfig(physics=False, ground=False, level_feet=0.0, ground_band=0.0,
                              sampler=SamplerConfig(steps, 0, sample=False, mirror=mode))
        est = SlidingWindowEstimator(models, hum, cam, cfg, seed=0)
        est.reset()
        frames = []
        for f in range(len(points)):
            frames += est.push(f, points[f])
        frames += est.flush()
        assert [fr.stamp for fr in frames] == list(range(len(points)))
        have = np.array([fr.kinematic is not None for fr in frames])
        return have, np.array([fr.kinematic for fr in frames if fr.kinematic is not None])

    gaps = {}
    for mode in ('none', mirror):
        have, q = estimate(kps, mode)
        have_twin, q_twin = estimate(twin_kps, mode)
        np.testing.assert_array_equal(have, have_twin)
        gaps[mode] = np.abs(_camera_sites(kin, q_twin, cam) - _camera_sites(kin, q, cam)[:, COCO_MIRROR] * REFLECT)
    print(f'mirror {mirror}, T={steps}: the mirror image\'s estimate against the reflected estimate, largest / mean '
          f'difference {1e3 * gaps[mirror].max():.2f} / {1e3 * gaps[mirror].mean():.3f} mm; one pass: '
          f'{1e3 * gaps["none"].max():.0f} / {1e3 * gaps["none"].mean():.1f} mm')
    assert gaps[mirror].max() < 5e-3
    assert gaps['none'].mean() > 10 * gaps[mirror].mean()


def test_the_mirror_setting_is_checked():
    from physguide_perception.sampling import EstimatorConfig, SamplerConfig
    EstimatorConfig(sampler=SamplerConfig(mirror='all')).validate()
    with pytest.raises(ValueError, match='mirror'):
        EstimatorConfig(sampler=SamplerConfig(mirror='both')).validate()
    with pytest.raises(ValueError, match='motion'):
        mirror_motion(np.zeros((3, 10)))
    with pytest.raises(ValueError, match='features'):
        mirror_features(np.zeros((3, 10)))
    assert replace(SamplerConfig(), mirror='encoder').mirror == 'encoder'
