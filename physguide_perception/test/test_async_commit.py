"""A commit simulated while the estimator goes on (the node's service backend does that): the same
final frames as a backend that simulates at once, bit for bit and in order, each exactly once; a
commit's frames come out of poll() when its simulation is done, and abandon() reports them when
it never is. ROS-free, the shipped networks, the in-process tracker."""

import numpy as np
import pytest

from physguide_perception.runtime import MotionModels
from physguide_perception.sampling import EstimatorConfig, LocalTracker, SlidingWindowEstimator
from physguide_physics.tracker import Tracker

from walk_sample import load_sample_walk


class LaterCall:
    """A commit that is simulated only when its result is asked for, and done only once released."""

    def __init__(self, backend, args):
        self.backend, self.args, self.released = backend, args, False

    def done(self) -> bool:
        return self.released

    def result(self):
        return LocalTracker.simulate(self.backend, *self.args)


class LaterTracker(LocalTracker):
    def __init__(self, tracker):
        super().__init__(tracker)
        self.calls: list[LaterCall] = []

    def simulate_async(self, qpos, commit, stamps, frames=None, fallback=None, tentative=False):
        self.calls.append(LaterCall(self, (qpos, commit, stamps, frames, fallback, tentative)))
        return self.calls[-1]


@pytest.fixture(scope='module')
def walk():
    return load_sample_walk()


@pytest.fixture(scope='module')
def models():
    return MotionModels()


def _frames(walk, models, backend, poll_every=0):
    kps, _, cam, hum = walk
    est = SlidingWindowEstimator(models, hum, cam, EstimatorConfig(), backend, seed=0)
    est.reset()
    out = []
    for f in range(len(kps)):
        out += est.push(f, kps[f])
        if poll_every and f % poll_every == 0 and isinstance(backend, LaterTracker):
            for call in backend.calls:
                call.released = True
            out += est.poll()
    return out + est.flush()


def test_an_asynchronous_commit_gives_the_same_frames_in_order_each_once(walk, models):
    kps, _, _, hum = walk
    now = _frames(walk, models, LocalTracker(Tracker(hum)))
    for poll_every in (0, 3):                # never released (waited for at the next step) / polled
        later = _frames(walk, models, LaterTracker(Tracker(hum)), poll_every)
        assert [fr.stamp for fr in later] == list(range(len(kps))) == [fr.stamp for fr in now]
        assert [fr.status for fr in later] == [fr.status for fr in now]
        for a, b in zip(later, now):
            if b.qpos is None:
                assert a.qpos is None
            else:
                np.testing.assert_array_equal(a.qpos, b.qpos)
                np.testing.assert_array_equal(a.kinematic, b.kinematic)


def test_a_commit_in_flight_comes_out_of_poll_when_done_and_abandon_reports_it(walk, models):
    kps, _, cam, hum = walk
    backend = LaterTracker(Tracker(hum))
    est = SlidingWindowEstimator(models, hum, cam, EstimatorConfig(), backend, seed=0)
    est.reset()
    out, f = [], 0
    while not backend.calls:                 # up to the first commit
        out += est.push(f, kps[f])
        f += 1
    assert out == [] and est.poll() == []    # sent, not simulated yet: nothing final
    backend.calls[0].released = True
    first = est.poll()
    assert [fr.stamp for fr in first] == list(range(len(first))) and len(first) > 0
    assert all(fr.qpos is not None for fr in first)
    while len(backend.calls) < 2:            # the next commit stays in flight
        assert est.push(f, kps[f]) == []
        f += 1
    lost = est.abandon()
    assert lost == list(range(len(first), f))   # in flight and pending: every frame since, once
