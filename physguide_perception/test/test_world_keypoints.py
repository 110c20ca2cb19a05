"""The detector's 3D keypoints in the estimator (ROS-free, the shipped networks): the shipped
sample walk with its 2D detections and synthetic 3D keypoints of the same frames
(:func:`physguide_physics.synth.observe_3d`), estimated with and without them."""

import numpy as np
import pytest

from physguide_perception.features import LANDMARK_DIM, LANDMARK_VALID, landmark_features
from physguide_perception.motion import Kinematics
from physguide_perception.resample import ResampledEstimator
from physguide_perception.runtime import MotionModels
from physguide_perception.sampling import EstimatorConfig, LocalTracker, SamplerConfig, SlidingWindowEstimator
from physguide_physics import metrics
from physguide_physics.synth import Landmark3DErrorModel, observe_3d
from physguide_physics.tracker import Tracker

from walk_sample import load_sample_walk, load_sample_walk_qpos


@pytest.fixture(scope='module')
def sample():
    kps, gt, cam, hum = load_sample_walk()
    # COCO-17 in the world: the humanoid's keypoint sites in the true motion (where a detector puts
    # its keypoints, and where the 2D detections of the sample were drawn from)
    joints, coco = Kinematics(hum)(load_sample_walk_qpos(hum))
    np.testing.assert_allclose(joints, gt, atol=1e-3)          # the truth's qpos is the truth's
    world = observe_3d(coco, cam, np.random.default_rng(0), Landmark3DErrorModel())
    return kps, gt, cam, hum, world, coco


@pytest.fixture(scope='module')
def models():
    return MotionModels()


def _run(sample, models, cfg, world=None, resampled=False):
    kps, gt, cam, hum, _, _ = sample
    est = SlidingWindowEstimator(models, hum, cam, cfg, LocalTracker(Tracker(hum)) if cfg.physics else None, seed=0)
    est.reset()
    if resampled:
        est = ResampledEstimator(est)
    frames = []
    for f in range(len(kps)):
        lm = None if world is None else world[f]
        frames += est.push(f * 33_333_333, kps[f], f, lm) if resampled else est.push(f, kps[f], lm)
    frames += est.flush()
    assert len(frames) == len(kps)
    frames.sort(key=lambda fr: fr.stamp)
    q = np.array([fr.qpos for fr in frames])
    _, coco = Kinematics(hum)(q)
    return coco, np.mean([fr.status == 'ok' for fr in frames])


def _pa12(coco, truth):
    return metrics.pa_mpjpe(coco[:, 5:], truth[:, 5:])


def test_the_shipped_encoder_takes_3d_keypoints_and_none_means_2d_alone(models):
    assert models.landmark_dim == LANDMARK_DIM
    rng = np.random.default_rng(0)
    feats = rng.normal(size=(16, 56))
    none = models.encode(feats)
    missing = models.encode(feats, np.full((16, 17, 4), np.nan))       # a bag without keypoints/world
    np.testing.assert_array_equal(none[0], missing[0])
    lm = np.concatenate([rng.normal(0, 0.3, (16, 17, 3)), np.ones((16, 17, 1))], axis=-1)
    assert np.abs(models.encode(feats, lm)[0] - none[0]).max() > 1e-3   # the input is used


def test_landmark_features_layout():
    lm = np.concatenate([np.arange(17 * 3, dtype=float).reshape(1, 17, 3) / 100, np.full((1, 17, 1), 0.8)], -1)
    lm = np.repeat(lm, 3, axis=0)
    lm[1] = np.nan                   # a frame without 3D
    lm[2, :14] = np.nan              # too few points
    f = landmark_features(lm)
    assert f.shape == (3, LANDMARK_DIM)
    np.testing.assert_allclose(f[0, :51], lm[0, :, :3].ravel())
    np.testing.assert_allclose(f[0, 51:68], 0.8)
    assert f[0, LANDMARK_VALID] == 1 and not f[1].any() and not f[2].any()
    assert not landmark_features(None, 4).any()
    with pytest.raises(ValueError):
        landmark_features(np.zeros((3, 17, 3)))


def test_3d_keypoints_make_the_encoder_estimate_better(sample, models):
    *_, world, truth = sample
    cfg = EstimatorConfig(physics=False, sampler=SamplerConfig(0, 0, sample=False))
    without, _ = _run(sample, models, cfg)
    with_3d, _ = _run(sample, models, cfg, world)
    e0, e1 = _pa12(without, truth), _pa12(with_3d, truth)
    seen = np.isfinite(world[:, :, 0]).all(axis=1)
    detector = _pa12(world[seen, :, :3], truth[seen])
    print(f'encoder mean PA-MPJPE (12 body keypoints): 2D {e0:.1f} mm, 2D + 3D {e1:.1f} mm; the 3D alone {detector:.1f}')
    # the encoder input and the blending into the final pose (physguide_perception.fusion) together
    # beat both the 2D estimate and the detector's own 3D
    assert e1 < e0 - 5.0 and e1 < detector - 5.0


def test_3d_keypoints_through_physics_guidance_and_resampling(sample, models):
    """Guided, the 3D keypoints pair with their frames through the resampler (the same estimate as
    without it), and over three draws of the 3D keypoints' errors the estimate is better than on
    2D alone and than the detector's 3D itself (on 11 validation clips PA-12 85.2 mm against 108.4
    without the blending and 103.8 for the detector's 3D; one short walk is a noisy test, hence the
    three draws and the margins)."""
    kps, gt, cam, hum, _, coco = sample
    without, ok0 = _run(sample, models, EstimatorConfig())
    e0 = _pa12(without, coco)
    e1, ok1, det = [], [], []
    for seed in range(3):
        world = observe_3d(coco, cam, np.random.default_rng(seed), Landmark3DErrorModel())
        seen = np.isfinite(world[:, :, 0]).all(axis=1)
        det.append(_pa12(world[seen, :, :3], coco[seen]))
        drawn = (kps, gt, cam, hum, world, coco)
        direct, _ = _run(drawn, models, EstimatorConfig(), world)
        resampled, ok = _run(drawn, models, EstimatorConfig(), world, resampled=True)
        np.testing.assert_allclose(resampled, direct, atol=1e-9)
        e1.append(_pa12(resampled, coco))
        ok1.append(ok)
    print(f'guided PA-MPJPE (12 body keypoints): 2D {e0:.1f} mm ({100 * ok0:.0f} % ok), '
          f'2D + 3D {", ".join(f"{e:.1f}" for e in e1)} mm ({100 * np.mean(ok1):.0f} % ok); '
          f'the 3D alone {", ".join(f"{e:.1f}" for e in det)} mm')
    assert np.mean(e1) < e0 - 5.0 and np.mean(e1) < np.mean(det) - 5.0 and min(ok1) >= ok0 - 0.05
