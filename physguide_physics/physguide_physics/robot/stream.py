"""Streaming side of the robot retargeter (ROS-free): frames assembled by stamp, then retargeted safely.

The human's simulated state arrives as several messages per frame (joint angles, root pose,
contacts, tracking status), each with the frame's stamp. :class:`FrameAssembler` collects
them by stamp and releases a frame, oldest first, once every part it waits for is there, once
a newer frame is complete, or once it is older than a timeout (then with the parts it has).
:class:`StreamRetargeter` turns one assembled frame into one robot command: it holds the last
command (with a reason) when the input is not finite, the tracker reports a failure, or the
solver fails; the human pose is low-passed before the solver (:class:`~.safety.HumanLowPass`)
and the solver's output goes through the velocity and limit clamps (:class:`~.safety.SafetyFilter`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .mapping import RobotRetargetError
from .retarget import RobotRetargeter
from dataclasses import replace

from .safety import HumanLowPass, SafetyConfig, SafetyFilter

PARTS = ('joints', 'root', 'contacts', 'status')


@dataclass
class Frame:
    """The parts of one input frame (None where a part did not arrive)."""

    stamp_ns: int
    joints: tuple | None = None          #: (names, positions)
    root: np.ndarray | None = None       #: (7,) x y z qw qx qy qz
    contacts: np.ndarray | None = None   #: (2,) bool, left and right foot
    status: bool | None = None           #: the tracker's success flag
    arrived: float = 0.0                 #: time the first part arrived (caller's clock, s)


@dataclass
class FrameAssembler:
    """Collects the parts of frames by stamp; ``wait_for`` names the parts besides ``joints``."""

    wait_for: tuple = ('root', 'contacts', 'status')
    timeout: float = 0.2                 #: s a frame waits for missing parts
    pending: dict = field(default_factory=dict)
    last_released: int = -1

    def add(self, part: str, stamp_ns: int, value, now: float) -> bool:
        """Store a part; False (dropped) when its frame was already released."""
        if part not in PARTS:
            raise ValueError(f'unknown part {part!r}')
        if stamp_ns <= self.last_released:
            return False
        frame = self.pending.get(stamp_ns)
        if frame is None:
            frame = self.pending[stamp_ns] = Frame(stamp_ns, arrived=now)
        setattr(frame, part, value)
        return True

    def _complete(self, f: Frame) -> bool:
        return f.joints is not None and all(getattr(f, p) is not None for p in self.wait_for)

    def ready(self, now: float) -> list[Frame]:
        """Frames to process now, oldest first (frames without joint angles are dropped when released)."""
        out = []
        stamps = sorted(self.pending)
        newest_complete = max((s for s in stamps if self._complete(self.pending[s])), default=None)
        for s in stamps:
            f = self.pending[s]
            if self._complete(f) or (newest_complete is not None and s < newest_complete) \
                    or now - f.arrived > self.timeout:
                del self.pending[s]
                self.last_released = s
                if f.joints is not None:
                    out.append(f)
            else:
                break
        return out


@dataclass
class Command:
    """One robot command."""

    stamp_ns: int
    positions: np.ndarray               #: (n,) joint angles, safe (limits, velocity, low-pass)
    velocities: np.ndarray              #: (n,) rad/s from the previous command
    base: np.ndarray                    #: (7,) robot floating base pose, filtered
    ok: bool                            #: retargeted from this frame (False: held)
    reason: str                         #: 'ok', 'invalid_input', 'tracking_failed', 'retarget_failed'
    message: str = ''
    effector_error: float = 0.0         #: mean effector error of the solve (m)


class StreamRetargeter:
    """Assembled frames -> safe robot commands, one per frame."""

    def __init__(self, retargeter: RobotRetargeter, safety: SafetyConfig = SafetyConfig()):
        self.rt = retargeter
        # the low-pass runs on the human input (stance pins stay exact); after the solver only
        # the velocity and limit clamps
        self.prefilter = HumanLowPass(safety.cutoff_hz)
        self.filter = SafetyFilter(retargeter.lower, retargeter.upper, retargeter.velocity_limit,
                                   replace(safety, cutoff_hz=0.0))
        self.hinges = list(retargeter.humanoid.hinges)
        self._index = {n: i for i, n in enumerate(self.hinges)}
        self.rest_root = retargeter.humanoid.rest_qpos()[:7]
        self.reset()

    def reset(self) -> None:
        """Start again from the robot's rest pose (the held pose until the first good frame)."""
        self.rt.reset()
        self.prefilter.reset()
        rest = self.rt.rest_qpos
        self.filter.reset(rest[self.rt.qadr])
        self.filter.base = rest[:7].copy()
        self._prev = self.filter.last.copy()
        self._stamp = None
        self.holds = 0

    def input_lost(self) -> None:
        """The input stopped: the next frame re-initialises the solver; the command continues from the
        held pose, rate-limited."""
        self.rt.reset()
        self.prefilter.reset()

    def human_qpos(self, frame: Frame) -> tuple[np.ndarray | None, str]:
        """(humanoid qpos, '') or (None, why) from a frame's joint angles and root pose."""
        names, pos = frame.joints
        if len(names) != len(pos):
            return None, f'{len(names)} joint names but {len(pos)} positions'
        q = np.concatenate([self.rest_root if frame.root is None else np.asarray(frame.root, float),
                            np.zeros(len(self.hinges))])
        seen = np.zeros(len(self.hinges), bool)
        for n, v in zip(names, pos):
            i = self._index.get(n)
            if i is not None:
                q[7 + i] = v
                seen[i] = True
        if not seen.all():
            missing = [h for h, s in zip(self.hinges, seen) if not s]
            return None, f'joint_states lacks {len(missing)} of the humanoid\'s joints: {", ".join(missing[:5])}'
        if not np.all(np.isfinite(q)):
            return None, 'NaN or infinite joint angle or root pose'
        return q, ''

    def process(self, frame: Frame) -> Command:
        dt = 1.0 / self.rt.config.fps if self._stamp is None else (frame.stamp_ns - self._stamp) * 1e-9
        dt = float(np.clip(dt, 0.25 / self.rt.config.fps, 1.0))
        self._stamp = frame.stamp_ns
        q, why = self.human_qpos(frame)
        reason, err, target, base = 'ok', 0.0, None, None
        if q is None:
            reason = 'invalid_input'
        elif frame.status is False:
            reason, why = 'tracking_failed', 'the physics tracker reported a failed frame'
        else:
            try:
                res = self.rt.step(self.prefilter(q, dt), frame.contacts)
                target, base, err = res.joints, res.qpos[:7], float(np.mean(res.effector_error))
                if not (np.all(np.isfinite(target)) and np.all(np.isfinite(base))):
                    raise RobotRetargetError('the solver returned non-finite values')
            except Exception as exc:  # noqa: BLE001 - any solver failure holds the robot
                reason, why, target = 'retarget_failed', str(exc), None
                self.rt.reset()
                self.prefilter.reset()
        if target is None:
            out = self.filter.hold()
            self.holds += 1
        else:
            out = self.filter(target, dt, base=base)
        vel = (out - self._prev) / dt
        self._prev = out.copy()
        return Command(frame.stamp_ns, out, vel, self.filter.base.copy(), target is not None, reason, why, err)

    def trajectory(self, cmd: Command, horizon: int, dt: float) -> np.ndarray:
        """(horizon + 1, n) positions: the command, then constant velocity, within the ranges."""
        k = np.arange(horizon + 1)[:, None] * dt
        return np.clip(cmd.positions + cmd.velocities * k, self.filter.lower, self.filter.upper)
