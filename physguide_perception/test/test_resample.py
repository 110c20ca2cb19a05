"""Any frame rate: 60 fps and irregular input against the 30 fps ground truth (the shipped sample:
a real CMU walk through the detector-error model), through the real networks and the MuJoCo
tracker."""

import numpy as np
import pytest

from physguide_perception.motion import Kinematics
from physguide_perception.resample import ResampledEstimator, interpolate_qpos
from physguide_perception.runtime import MotionModels
from physguide_perception.sampling import EstimatorConfig, LocalTracker, SlidingWindowEstimator
from physguide_physics.tracker import Tracker

from walk_sample import load_sample_walk

PERIOD = 1_000_000_000 // 30


@pytest.fixture(scope='module')
def sample():
    return load_sample_walk()


def _estimator(sample, models):
    kps, gt, cam, hum = sample
    est = SlidingWindowEstimator(models, hum, cam, EstimatorConfig(), LocalTracker(Tracker(hum)), seed=0)
    est.reset()
    return est


def _error_mm(results: dict, gt: np.ndarray, hum, frames) -> float:
    """Mean pelvis-aligned joint error of the outputs at the given 30 fps frames."""
    kin = Kinematics(hum)
    q = np.array([results[f] for f in frames])
    j, _ = kin(q)
    g = gt[list(frames)]
    return float(np.linalg.norm((j - j[:, :1]) - (g - g[:, :1]), axis=-1).mean() * 1000)


@pytest.fixture(scope='module')
def models():
    return MotionModels()


@pytest.fixture(scope='module')
def baseline(sample, models):
    kps, gt, cam, hum = sample
    est = _estimator(sample, models)
    frames = []
    for f in range(len(kps)):
        frames += est.push(f * PERIOD, kps[f])
    frames += est.flush()
    assert [fr.stamp for fr in frames] == [f * PERIOD for f in range(len(kps))]
    out = {fr.stamp // PERIOD: fr.qpos for fr in frames if fr.qpos is not None}
    ok = np.mean([fr.status == 'ok' for fr in frames])
    return out, ok


def test_30_fps_input_is_passed_through_frame_for_frame(sample, models, baseline):
    kps, gt, cam, hum = sample
    wrapped = ResampledEstimator(_estimator(sample, models), rate=30.0)
    res = []
    for f in range(40):                      # stamps jitter by up to 3 ms, as a camera's do
        res += wrapped.push(f * PERIOD + (f % 3) * 1_000_000, kps[f])
    res += wrapped.flush()
    assert [r.stamp for r in res] == [f * PERIOD + (f % 3) * 1_000_000 for f in range(40)]
    assert [r.grid_stamp for r in res] == [r.stamp for r in res]        # the grid took every input's stamp


def test_60_fps_input_against_the_30_fps_ground_truth(sample, models, baseline):
    kps, gt, cam, hum = sample
    base, base_ok = baseline
    half = PERIOD // 2
    # 60 fps detections: the recorded ones, and one between each two (their midpoint)
    inputs = []
    for f in range(len(kps) - 1):
        inputs.append((2 * f * half, kps[f]))
        inputs.append(((2 * f + 1) * half, 0.5 * (kps[f] + kps[f + 1])))
    wrapped = ResampledEstimator(_estimator(sample, models), rate=30.0)
    res = []
    for ns, kp in inputs:
        res += wrapped.push(ns, kp)
    res += wrapped.flush()
    assert [r.stamp for r in res] == [ns for ns, _ in inputs]            # one result per input, in order
    assert {r.grid_stamp for r in res} <= {ns for ns, _ in inputs[::2]}  # physics at every other input
    out = {r.stamp // half: r.qpos for r in res if r.qpos is not None}
    even = [f for f in range(len(kps) - 1) if 2 * f in out and f in base]
    e60 = _error_mm({f: out[2 * f] for f in even}, gt, hum, even)
    e30 = _error_mm(base, gt, hum, even)
    ok60 = np.mean([r.status == 'ok' for r in res])
    assert e60 < e30 + 10.0, (e60, e30)
    assert ok60 > base_ok - 0.05
    # the frames between: their pose lies between the neighbours' (interpolated, not made up)
    odd = [f for f in range(len(kps) - 2) if 2 * f + 1 in out and 2 * f in out and 2 * f + 2 in out]
    mid = np.array([interpolate_qpos(out[2 * f], out[2 * f + 2], 0.5) for f in odd])
    assert np.abs(np.array([out[2 * f + 1] for f in odd]) - mid).max() < 1e-9


def test_irregular_input_with_dropped_frames(sample, models, baseline):
    kps, gt, cam, hum = sample
    base, _ = baseline
    rng = np.random.default_rng(5)
    kept = [0] + [f for f in range(1, len(kps)) if rng.random() > 0.25]    # a quarter of the frames lost
    assert len(kept) < 0.85 * len(kps)
    wrapped = ResampledEstimator(_estimator(sample, models), rate=30.0)
    res = []
    for f in kept:
        res += wrapped.push(f * PERIOD + int(rng.integers(-2, 3)) * 1_000_000, kps[f])
    res += wrapped.flush()
    assert len(res) == len(kept)
    out = {int(round(r.stamp / PERIOD)): r.qpos for r in res if r.qpos is not None}
    common = [f for f in kept if f in out and f in base]
    assert len(common) > 0.9 * len(kept)
    assert _error_mm(out, gt, hum, common) < _error_mm(base, gt, hum, common) + 15.0
