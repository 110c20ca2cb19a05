"""Safety stage between the retargeter and a robot (ROS-free): low-pass, velocity and limit clamps, hold.

Per output frame, in this order:

1. a first-order low-pass per joint, ``y += a (q - y)`` with ``a = 1 - exp(-2 pi f_c dt)``
   (``f_c`` the cutoff in Hz; 0 turns it off). The default 8 Hz keeps human motion (most of it
   below 5 Hz) and takes out frame-to-frame jitter of the estimate; at 30 Hz input, ``a = 0.81``
   and the added lag is about ``1 / (2 pi f_c)`` = 20 ms. When the floating base pose is given
   too, it goes through the same filter (position, and the quaternion by normalised
   interpolation), so that the whole pose lags coherently: a foot pinned by the retargeter stays
   pinned in the filtered pose, where filtering the joints alone would make it slide by the
   base's speed times the lag;
2. a velocity clamp: no joint moves more than ``v_max dt`` from the previous output;
3. a clamp to the joint ranges (shrunk by ``margin``).

A command that is not finite (or that the caller marks as failed) is not used: :meth:`hold`
repeats the last output. The stage never returns NaN; before its first good command it has
nothing to hold and says so (``None``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class SafetyConfig:
    """Settings of :class:`SafetyFilter`."""

    cutoff_hz: float = 8.0          #: low-pass cutoff per joint (Hz); 0: no filtering
    margin: float = 0.0             #: rad kept clear of each joint limit


class SafetyFilter:
    """Low-pass, velocity clamp and limit clamp on joint commands; holds the last output."""

    def __init__(self, lower: np.ndarray, upper: np.ndarray, velocity_limit: np.ndarray,
                 config: SafetyConfig = SafetyConfig()):
        self.lower = np.asarray(lower, float) + config.margin
        self.upper = np.asarray(upper, float) - config.margin
        self.velocity_limit = np.asarray(velocity_limit, float)
        if not (self.lower.shape == self.upper.shape == self.velocity_limit.shape):
            raise ValueError('lower, upper and velocity_limit must have the same shape')
        if np.any(self.lower > self.upper):
            raise ValueError('the margin leaves an empty range for some joint')
        if np.any(self.velocity_limit <= 0) or config.cutoff_hz < 0:
            raise ValueError('velocity limits must be positive and the cutoff not negative')
        self.config = config
        self.last: np.ndarray | None = None          #: last output
        self.base: np.ndarray | None = None          #: last filtered base pose (x y z qw qx qy qz)
        self._smooth: np.ndarray | None = None       #: low-pass state

    def reset(self, q: np.ndarray | None = None) -> None:
        """Forget the state; with ``q``, start from it (clamped to the ranges)."""
        self.base = None
        if q is None:
            self.last = self._smooth = None
        else:
            self.last = np.clip(np.asarray(q, float), self.lower, self.upper)
            self._smooth = self.last.copy()

    def alpha(self, dt: float) -> float:
        fc = self.config.cutoff_hz
        return 1.0 if fc <= 0 else float(1.0 - np.exp(-2.0 * np.pi * fc * dt))

    def __call__(self, q: np.ndarray, dt: float, base: np.ndarray | None = None) -> np.ndarray | None:
        """The safe command for ``q`` after ``dt`` seconds; the held one when ``q`` is not finite.
        ``base`` (7,): the floating base pose of the same frame, filtered alongside into :attr:`base`."""
        q = np.asarray(q, float)
        if q.shape != self.lower.shape or not np.all(np.isfinite(q)) or not np.isfinite(dt) or dt <= 0:
            return self.hold()
        if base is not None:
            base = np.asarray(base, float)
            if base.shape != (7,) or not np.all(np.isfinite(base)):
                return self.hold()
        if self.last is None:
            self.reset(q)
            self.base = None if base is None else base.copy()
            return self.last.copy()
        a = self.alpha(dt)
        if base is not None:
            if self.base is None:
                self.base = base.copy()
            else:
                quat = base[3:] if float(base[3:] @ self.base[3:]) >= 0 else -base[3:]
                self.base[:3] += a * (base[:3] - self.base[:3])
                self.base[3:] += a * (quat - self.base[3:])
                self.base[3:] /= np.linalg.norm(self.base[3:])
        self._smooth = self._smooth + a * (q - self._smooth)
        step = np.clip(self._smooth - self.last, -self.velocity_limit * dt, self.velocity_limit * dt)
        self.last = np.clip(self.last + step, self.lower, self.upper)
        return self.last.copy()

    def hold(self) -> np.ndarray | None:
        """Repeat the last output (None before the first one); the low-pass restarts from it."""
        if self.last is None:
            return None
        self._smooth = self.last.copy()
        return self.last.copy()
