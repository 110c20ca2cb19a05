"""Safety stage between the human motion and a robot (ROS-free): low-pass, velocity and limit clamps, hold.

Per frame, in this order:

1. :class:`HumanLowPass`, before the solver: a first-order low-pass on the human's pose (root
   position, root orientation by normalised interpolation, hinge angles), ``y += a (q - y)``
   with ``a = 1 - exp(-2 pi f_c dt)`` (``f_c`` the cutoff in Hz; 0 turns it off). The default
   8 Hz keeps human motion (most of it below 5 Hz) and takes out frame-to-frame jitter; at
   30 Hz input, ``a = 0.81`` and the added lag is about ``1 / (2 pi f_c)`` = 20 ms. Filtering
   the input rather than the robot's joints keeps the solver's hard stance constraints exact:
   a low-pass on the output joints moves a pinned foot (by 1 to 2 cm at touch-down);
2. :class:`SafetyFilter`, after the solver: a velocity clamp (no joint moves more than
   ``v_max dt`` from the previous output) and a clamp to the joint ranges (shrunk by
   ``margin``); it can low-pass the joints too (``cutoff_hz``), which the streaming
   retargeter leaves off for the reason above.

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

    cutoff_hz: float = 8.0          #: low-pass cutoff (Hz) on the human input (streaming) or the joints; 0: off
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
        return low_pass_alpha(self.config.cutoff_hz, dt)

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


def low_pass_alpha(cutoff_hz: float, dt: float) -> float:
    """Blend factor of a first-order low-pass with cutoff ``cutoff_hz`` over ``dt`` seconds."""
    return 1.0 if cutoff_hz <= 0 else float(1.0 - np.exp(-2.0 * np.pi * cutoff_hz * dt))


class HumanLowPass:
    """First-order low-pass on humanoid qpos (x y z, qw qx qy qz, hinge angles)."""

    def __init__(self, cutoff_hz: float):
        if cutoff_hz < 0:
            raise ValueError('the cutoff must not be negative')
        self.cutoff_hz = cutoff_hz
        self.state: np.ndarray | None = None

    def reset(self) -> None:
        self.state = None

    def __call__(self, q: np.ndarray, dt: float) -> np.ndarray:
        q = np.asarray(q, float)
        if self.state is None or self.state.shape != q.shape:
            self.state = q.copy()
            return q.copy()
        a = low_pass_alpha(self.cutoff_hz, dt)
        s = self.state
        quat = q[3:7] if float(q[3:7] @ s[3:7]) >= 0 else -q[3:7]
        s[:3] += a * (q[:3] - s[:3])
        s[3:7] += a * (quat - s[3:7])
        s[3:7] /= np.linalg.norm(s[3:7])
        s[7:] += a * (q[7:] - s[7:])
        return s.copy()
