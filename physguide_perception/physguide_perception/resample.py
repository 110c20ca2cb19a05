"""Any input frame rate: keypoints resampled to the networks' rate, results back at the input stamps
(ROS-free: numpy).

The networks and the tracker work at one rate (30 Hz: the data set's). Cameras give 24, 25, 30,
50 or 60 fps, or drop frames. :class:`ResampledEstimator` wraps a
:class:`~physguide_perception.sampling.SlidingWindowEstimator`:

* the input stamps define time. A grid at the networks' period starts at the first input; each
  grid point that lies within ``snap`` periods of an input stamp takes that stamp (so a 30 fps
  stream keeps its own stamps, frame for frame, and a 60 fps stream every other stamp), the next
  point is one period later;
* each grid frame's keypoints are interpolated linearly between the two inputs around it (their
  confidence is the lower of the two); where those inputs are more than ``max_gap_s`` apart or
  one of them has no detection, the nearer input is used if it lies within half a period, else
  the grid frame has no detection (the estimator fills it in);
* each input frame gets one result when the grid frames around it are final: the status of the
  nearest grid frame, and the output and kinematic poses interpolated at its stamp (linear for
  positions and angles, normalized linear for the root quaternion).

The tracker commits the grid frames, so the physics outputs (joint_states, contacts, ...) come at
the grid stamps: every input stamp of a stream at the networks' rate, every other of a stream at
twice it, and grid stamps between the inputs of other rates; each input stamp's pose is on
``motion/kinematic`` and its status on ``motion/status``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .sampling import NETWORK_RATE_HZ, FinalFrame


@dataclass
class InputResult:
    """The estimator's verdict on one input frame (the stamp it came with)."""

    stamp: object
    qpos: np.ndarray | None
    kinematic: np.ndarray | None
    success: bool
    status: str
    grid_stamp: object = None          #: the grid frame whose status this is
    contacts: list = field(default_factory=list)


def stamp_ns(stamp) -> int:
    """Nanoseconds of an integer stamp or of a builtin_interfaces/Time."""
    if hasattr(stamp, 'nanosec'):
        return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)
    return int(stamp)


def _has_detection(kp: np.ndarray) -> bool:
    return bool(np.isfinite(kp[:, :2]).all(axis=1).any() and np.nansum(kp[:, 2]) > 0)


def _interp_keypoints(a: np.ndarray, b: np.ndarray, w: float) -> np.ndarray:
    """Rows of (17, 7): 2D keypoints and confidence, then the detector's 3D and its confidence
    (NaN where either input has none)."""
    out = (1.0 - w) * a + w * b
    out[:, 2] = np.fmin(a[:, 2], b[:, 2])
    out[:, 6] = np.minimum(a[:, 6], b[:, 6])
    bad = ~(np.isfinite(a[:, :2]).all(axis=1) & np.isfinite(b[:, :2]).all(axis=1))
    out[bad, :3] = np.nan
    return out


def interpolate_qpos(a: np.ndarray | None, b: np.ndarray | None, w: float) -> np.ndarray | None:
    """qpos between ``a`` (w = 0) and ``b`` (w = 1): linear, the root quaternion normalized."""
    if a is None or b is None:
        return a if w < 0.5 else b
    qa, qb = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if qa[3:7] @ qb[3:7] < 0:
        qb = qb.copy()
        qb[3:7] *= -1
    out = (1.0 - w) * qa + w * qb
    out[3:7] /= max(np.linalg.norm(out[3:7]), 1e-12)
    return out


class ResampledEstimator:
    """A :class:`SlidingWindowEstimator` fed at its own rate from input at any rate (see the
    module docstring). Stamps are integers in nanoseconds; ``make_stamp(ns)`` turns a grid time
    into the stamp object the estimator and its tracker get (a builtin_interfaces/Time in the
    node; the identity by default)."""

    def __init__(self, estimator, rate: float = NETWORK_RATE_HZ, snap: float = 0.25, max_gap_s: float = 0.25,
                 make_stamp: Callable[[int], object] | None = None):
        if not rate > 0:
            raise ValueError(f'rate {rate}: must be positive')
        if not 0.0 <= snap < 0.5:
            raise ValueError(f'snap {snap}: must lie in [0, 0.5)')
        self.estimator = estimator
        self.period = int(round(1e9 / rate))
        self.snap = snap
        self.max_gap = int(round(max_gap_s * 1e9))
        self.make_stamp = make_stamp or (lambda ns: ns)
        self._reset()

    def _reset(self) -> None:
        self._inputs: list[tuple[int, np.ndarray, object]] = []   # (ns, keypoints, stamp) not yet used up
        self._next_grid: int | None = None
        self._grid: set[int] = set()              # grid times (ns) pushed and not yet final
        self._waiting: list[tuple[int, object]] = []              # input (ns, stamp) without a result
        self._final: list[tuple[int, FinalFrame]] = []            # recent final grid frames (ns, frame)

    @property
    def pending(self) -> int:
        """Input frames without a result yet."""
        return len(self._waiting)

    def set_camera(self, camera) -> None:
        self.estimator.set_camera(camera)

    def kinematics(self, qpos):
        return self.estimator.kinematics(qpos)

    def push(self, stamp_ns: int, keypoints: np.ndarray, stamp=None,
             landmarks: np.ndarray | None = None) -> list[InputResult]:
        """One input frame ((17, 3) pixels and confidence; NaN: no detection) at ``stamp_ns``
        (increasing), optionally with the detector's 3D keypoints ((17, 4), interpolated like the
        keypoints); ``stamp`` is returned with its result (default ``stamp_ns``)."""
        lm = np.full((17, 4), np.nan) if landmarks is None else np.asarray(landmarks, np.float64).reshape(17, 4)
        kp = np.concatenate([np.asarray(keypoints, dtype=np.float64).reshape(17, 3), lm], axis=1)
        self._inputs.append((int(stamp_ns), kp, stamp_ns if stamp is None else stamp))
        self._waiting.append((int(stamp_ns), stamp_ns if stamp is None else stamp))
        if self._next_grid is None:
            self._next_grid = int(stamp_ns)
        finals: list[FinalFrame] = []
        # every grid point up to the newest input can be made now
        newest = self._inputs[-1][0]
        while self._next_grid - self.snap * self.period <= newest:
            g = self._snapped(self._next_grid)
            if g > newest:
                break                              # no input snaps to it, and it lies ahead of the newest
            finals += self._push_grid(g)
            self._next_grid = g + self.period
        return self._resolve(finals)

    def flush(self) -> list[InputResult]:
        """Commit everything pending (end of stream, or the person left); then start afresh."""
        finals = self.estimator.flush()
        out = self._resolve(finals, final=True)
        self._reset()
        return out

    def poll(self) -> list[InputResult]:
        """Results that a commit simulated meanwhile completes (see SlidingWindowEstimator.poll)."""
        return self._resolve(self.estimator.poll())

    def reset(self) -> None:
        self.estimator.reset()
        self._reset()

    def abandon(self) -> list:
        """Drop the pending frames; returns the stamps of the inputs that got no result."""
        self.estimator.abandon()
        stamps = [st for _, st in self._waiting]
        self._reset()
        return stamps

    # -- grid ----------------------------------------------------------------------------------
    def _snapped(self, g: int) -> int:
        tol = self.snap * self.period
        near = min((ns for ns, _, _ in self._inputs if abs(ns - g) <= tol), key=lambda ns: abs(ns - g), default=None)
        return g if near is None else near

    def _keypoints_at(self, g: int) -> np.ndarray:
        before = [(ns, kp) for ns, kp, _ in self._inputs if ns <= g]
        after = [(ns, kp) for ns, kp, _ in self._inputs if ns >= g]
        a, b = before[-1], after[0]
        if a[0] == b[0]:
            return a[1].copy()
        both = _has_detection(a[1]) and _has_detection(b[1])
        if both and b[0] - a[0] <= self.max_gap:
            return _interp_keypoints(a[1], b[1], (g - a[0]) / (b[0] - a[0]))
        near = a if g - a[0] <= b[0] - g else b
        if abs(near[0] - g) <= self.period // 2:
            return near[1].copy()
        return np.full((17, 7), np.nan)

    def _push_grid(self, g: int) -> list[FinalFrame]:
        kp = self._keypoints_at(g)
        stamp = self.make_stamp(g)
        self._grid.add(g)
        lm = kp[:, 3:] if np.isfinite(kp[:, 3]).any() else None
        finals = self.estimator.push(stamp, kp[:, :3], lm)
        # inputs older than the one just before g are not needed for later grid points
        keep = max(0, max(i for i, (ns, _, _) in enumerate(self._inputs) if ns <= g))
        del self._inputs[:keep]
        return finals

    # -- results at the input stamps -------------------------------------------------------------
    def _resolve(self, finals: list[FinalFrame], final: bool = False) -> list[InputResult]:
        for fr in finals:
            ns = stamp_ns(fr.stamp)
            if ns not in self._grid:              # not one of ours
                continue
            self._grid.discard(ns)
            self._final.append((ns, fr))
        out = []
        while self._waiting and self._final:
            ns, stamp = self._waiting[0]
            later = next((k for k, (g, _) in enumerate(self._final) if g >= ns), None)
            if later is None and not final:
                break                              # the grid frame after this input is not final yet
            if later is None:
                k0 = k1 = len(self._final) - 1
            elif self._final[later][0] == ns or later == 0:
                k0 = k1 = later
            else:
                k0, k1 = later - 1, later
            (g0, f0), (g1, f1) = self._final[k0], self._final[k1]
            w = 0.0 if g1 == g0 else (ns - g0) / (g1 - g0)
            near = f0 if w < 0.5 else f1
            qpos = interpolate_qpos(f0.qpos, f1.qpos, w) if f0.qpos is not None and f1.qpos is not None \
                else near.qpos
            kin = interpolate_qpos(f0.kinematic, f1.kinematic, w) \
                if f0.kinematic is not None and f1.kinematic is not None else near.kinematic
            out.append(InputResult(stamp, qpos, kin, near.success, near.status, near.stamp, near.contacts))
            self._waiting.pop(0)
            del self._final[:max(0, k0)]           # keep the grid frame before the next input
        return out
