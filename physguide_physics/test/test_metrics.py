"""Metrics on hand-made trajectories with known answers."""

import numpy as np
import pytest

from physguide_physics import metrics


def _rot_z(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def test_mpjpe_and_pa_mpjpe():
    gt = np.random.default_rng(0).normal(size=(5, 24, 3))
    assert metrics.mpjpe(gt + [0.01, 0, 0], gt) == pytest.approx(10.0)
    moved = 2.0 * gt @ _rot_z(0.7).T + [1, 2, 3]       # similarity transform: PA removes it
    assert metrics.pa_mpjpe(moved, gt) == pytest.approx(0.0, abs=1e-9)
    assert metrics.mpjpe(moved, gt) > 100


def test_smoothness_and_acceleration():
    t = np.arange(10, dtype=float)
    gt = np.zeros((10, 1, 3))
    gt[:, 0, 0] = 0.01 * t                             # 10 mm per frame
    jitter = gt.copy()
    jitter[::2, 0, 1] += 0.002                          # 2 mm sideways every other frame
    es, ss = metrics.smoothness_error(gt, gt)
    assert es == 0 and ss == 0
    es, _ = metrics.smoothness_error(jitter, gt)
    assert es == pytest.approx(np.hypot(10, 2) - 10, rel=1e-6)
    assert metrics.acceleration_error(gt, gt) == 0
    assert metrics.acceleration_error(jitter, gt) == pytest.approx(4.0)


def test_foot_metrics():
    feet = np.zeros((4, 1, 3))
    feet[:, 0, 0] = [0, 0.005, 0.010, 0.5]               # slides 5 mm per frame, then lifts off
    contact = np.array([[True], [True], [True], [False]])
    assert metrics.foot_skating(feet, contact) == pytest.approx(5.0)
    assert metrics.foot_skating(feet, np.zeros((4, 1), bool)) == 0.0
    assert metrics.foot_height_error(feet + [0, 0, 0.02], feet) == pytest.approx(20.0)
    lowest = np.array([0.0, -0.004, 0.01, -0.002])
    assert metrics.ground_penetration(lowest) == pytest.approx(3.0)
    assert metrics.max_penetration(lowest) == pytest.approx(4.0)
    assert metrics.floating(np.array([0.02, 0.0, 0.5]), np.array([True, True, False])) == pytest.approx(10.0)
    assert metrics.success_rate([True, False, True, True]) == 0.75


def test_stance_ankle_error_counts_only_the_ground_truths_stance():
    gt = np.full((10, 2), 0.08)
    est = gt.copy()
    est[:, 0] += 0.12                      # a crouched, tiptoe left ankle: 12 cm too high
    contact = np.zeros((10, 2), bool)
    contact[:5, 0] = True                  # left stance in the first half
    contact[5:, 1] = True                  # right stance in the second
    assert metrics.stance_ankle_error(est, gt, contact) == pytest.approx(60.0)   # half the stance frames off by 120 mm
    est[5:, 0] += 1.0                      # swing-phase error does not count
    assert metrics.stance_ankle_error(est, gt, contact) == pytest.approx(60.0)
    assert np.isnan(metrics.stance_ankle_error(est, gt, np.zeros((10, 2), bool)))
