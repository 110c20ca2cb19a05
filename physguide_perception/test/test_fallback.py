"""The encoder mean's window as the tracker's fallback (``EstimatorConfig.fallback``): a commit of
the denoised window whose frames fail is replaced by the mean's where that tracks every committed
frame, and the final frames say so (their kinematic poses are the mean's, all tracked); each commit
is tentative first, and the mean's window is sent only with a commit the tracker declined; without
failures nothing changes; a commit simulated while the estimator goes on gives the same frames.
ROS-free, the shipped networks, the in-process tracker (a stricter ``fail_error`` than the
default, so that the sample walk has failures to fall back from)."""

import numpy as np
import pytest

from physguide_perception.runtime import MotionModels
from physguide_perception.sampling import EstimatorConfig, LocalTracker, SlidingWindowEstimator
from physguide_physics.tracker import Tracker, TrackerConfig

from walk_sample import load_sample_walk

STRICT = TrackerConfig(fail_error=0.12)


class Recording(LocalTracker):
    """The in-process tracker; keeps each commit's stamps, fallback window, reference and outcome,
    and the tentative commits it declined (stamps, reference)."""

    def __init__(self, tracker):
        super().__init__(tracker)
        self.commits, self.declined = [], []

    def simulate(self, qpos, commit, stamps=None, frames=None, fallback=None, tentative=False):
        res = super().simulate(qpos, commit, stamps, frames, fallback, tentative)
        if commit and res.committed:
            self.commits.append((list(stamps[:commit]), None if fallback is None else np.array(fallback[:commit]),
                                 np.array(qpos[:commit]), res))
        elif commit:
            assert tentative
            self.declined.append((list(stamps[:commit]), np.array(qpos[:commit])))
        return res


class Later:
    """A commit simulated only when its result is asked for (as the node's service backend does)."""

    def __init__(self, backend, args, kw):
        self.backend, self.args, self.kw = backend, args, kw

    def done(self) -> bool:
        return False

    def result(self):
        return Recording.simulate(self.backend, *self.args, **self.kw)


class LaterRecording(Recording):
    def simulate_async(self, qpos, commit, stamps, frames=None, fallback=None, tentative=False):
        return Later(self, (qpos, commit, stamps, frames), {'fallback': fallback, 'tentative': tentative})


@pytest.fixture(scope='module')
def walk():
    return load_sample_walk()


@pytest.fixture(scope='module')
def models():
    return MotionModels()


def _run(walk, models, backend, fallback=True, n=None):
    kps, _, cam, hum = walk
    est = SlidingWindowEstimator(models, hum, cam, EstimatorConfig(fallback=fallback), backend, seed=0)
    est.reset()
    out = []
    for f in range(len(kps) if n is None else n):
        out += est.push(f, kps[f])
    return out + est.flush(), est


@pytest.fixture(scope='module')
def strict(walk, models):
    """The walk through the strict tracker, the fallback on: (frames, estimator, backend)."""
    backend = Recording(Tracker(walk[3], STRICT))
    return (*_run(walk, models, backend), backend)


def test_a_failed_commit_is_replaced_by_the_encoder_means_window_where_it_tracks(walk, models, strict):
    kps, _, _, hum = walk
    frames, est, backend = strict
    assert [fr.stamp for fr in frames] == list(range(len(kps)))          # each frame once
    by_stamp = {fr.stamp: fr for fr in frames}
    used = [c for c in backend.commits if c[3].fallback]
    assert used, 'the strict tracker fails somewhere on the walk, and the mean tracks some of it'
    assert est.fallbacks == sum(len(c[0]) for c in used)
    # the mean's window goes only with a commit the tracker declined (one of its frames failed),
    # sent again at once with the same frames and reference
    declined = iter(backend.declined)
    for stamps, other, sent, res in backend.commits:
        if other is not None:
            again = next(declined)
            assert again[0] == stamps
            np.testing.assert_array_equal(again[1], sent)
        for k, st in enumerate(stamps):
            fr = by_stamp[st]
            np.testing.assert_array_equal(fr.qpos, res.qpos[k])
            assert fr.success == bool(res.success[k])
            # the frame's kinematic pose is the reference the tracker committed
            np.testing.assert_array_equal(fr.kinematic, other[k] if res.fallback else sent[k])
        if res.fallback:
            assert res.success[:len(stamps)].all()
            assert not np.array_equal(other, sent)
        elif other is not None:                  # declined, and the mean's window failed too
            assert not res.success[:len(stamps)].all()
    assert next(declined, None) is None
    assert 0 < len(backend.declined) < len(backend.commits)     # the mean's window made only where needed
    plain, _ = _run(walk, models, LocalTracker(Tracker(hum, STRICT)), fallback=False)
    assert sum(fr.success for fr in frames) > sum(fr.success for fr in plain)


def test_without_failures_the_fallback_changes_nothing(walk, models):
    """The default tracker follows the sample walk's denoised windows wherever the mean's would
    help: bit for bit the frames of the estimator without the fallback."""
    _, _, _, hum = walk
    backend = Recording(Tracker(hum))
    on, est = _run(walk, models, backend, n=64)
    off, _ = _run(walk, models, LocalTracker(Tracker(hum)), fallback=False, n=64)
    assert len(on) == len(off) == 64 and backend.commits
    assert est.fallbacks == 0 and not any(c[3].fallback for c in backend.commits)
    for a, b in zip(on, off):
        assert a.status == b.status
        if b.qpos is not None:
            np.testing.assert_array_equal(a.qpos, b.qpos)


def test_a_fallback_commit_simulated_later_gives_the_same_frames(walk, models, strict):
    """The node's backend answers a commit while the estimator goes on: the frames whose commit fell
    back, and the history the next windows join, are those of a backend that answers at once."""
    _, _, _, hum = walk
    now = strict[0]
    later, est = _run(walk, models, LaterRecording(Tracker(hum, STRICT)))
    assert est.fallbacks > 0
    assert [fr.stamp for fr in later] == [fr.stamp for fr in now]
    for a, b in zip(later, now):
        assert a.status == b.status
        if b.qpos is not None:
            np.testing.assert_array_equal(a.qpos, b.qpos)
            np.testing.assert_array_equal(a.kinematic, b.kinematic)
