"""Scoring conventions of `physguide eval` and the estimator's smoothing across estimates."""

import numpy as np

from physguide_perception.evaluate import clip_metrics
from physguide_perception.sampling import smooth_motion


def _walk(n, rng):
    gt = np.zeros((n, 24, 3))
    gt[:, :, 2] = np.linspace(0.0, 1.6, 24)
    gt[:, :, 0] = np.arange(n)[:, None] * 0.04
    pred = gt + rng.normal(0, 0.01, gt.shape)
    lowest = pred[:, :, 2].min(axis=1)
    contact = np.ones((n, 2), bool)
    return pred, gt, lowest, contact


def test_frames_without_a_pose_are_left_out_of_every_metric():
    rng = np.random.default_rng(0)
    pred, gt, lowest, contact = _walk(40, rng)
    success = np.ones(40, bool)
    success[5] = False
    have = np.ones(40, bool)
    have[20:30] = False                     # out of view: whatever stands there must not count
    pred[20:30] = 100.0
    lowest[20:30] = -5.0
    success[20:30] = False
    got = clip_metrics(pred, gt, lowest, contact, success, have)
    # the same as scoring the two runs on their own, weighted by their lengths
    a = clip_metrics(pred[:20], gt[:20], lowest[:20], contact[:20], success[:20])
    b = clip_metrics(pred[30:], gt[30:], lowest[30:], contact[30:], success[30:])
    for k in ('mpjpe', 'pa_mpjpe', 'e_s', 'accel_error', 'penetration'):
        assert np.isclose(got[k], (20 * a[k] + 10 * b[k]) / 30), k
    assert got['root_error'] < 30.0           # the poses 100 m away were not scored
    assert np.isclose(got['success'], 29 / 30)
    # with every frame counted the out-of-view frames dominate
    assert clip_metrics(pred, gt, lowest, contact, success)['root_error'] > 1e4
    # no run long enough: NaN, not an error
    none = clip_metrics(pred, gt, lowest, contact, success, np.arange(40) % 2 == 0)
    assert np.isnan(none['mpjpe']) and np.isclose(none['success'], 15 / 20)


def test_root_smoothing_has_its_own_width():
    rng = np.random.default_rng(1)
    q = np.zeros((30, 10))
    q[:, 3] = 1.0
    q[:, :3] = rng.normal(0, 0.05, (30, 3))
    q[:, 7:] = rng.normal(0, 0.2, (30, 3))
    same = smooth_motion(q, 2.0)
    wide = smooth_motion(q, 2.0, root_sigma=8.0)
    assert np.allclose(same[:, 3:], wide[:, 3:])                  # hinges and orientation alike
    jitter = lambda x: np.abs(np.diff(x, 2, axis=0)).mean()
    assert jitter(wide[:, :3]) < 0.5 * jitter(same[:, :3]) < jitter(q[:, :3])
    off = smooth_motion(q, 0.0, root_sigma=0.0)
    assert np.array_equal(off, q)
