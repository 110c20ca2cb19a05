"""Putting each window's kinematic estimate on the floor before it is tracked (ROS-free, numpy).

One camera says little of how far away a person is, and through the camera's pose that error
becomes one of height too: the estimator's kinematic poses (guided, with the detector's 3D, on
12 validation clips) had their lowest point 30 mm above the floor at the median of the frames
where the truth touches it, 76 mm under it at the 10th percentile and 136 mm above it at the
90th; single clips sat 22 cm under it and 31 cm above it. The tracker's character stands on the
floor whatever its reference does, and the residual root force it may use is small, so it
cannot follow a reference that floats or sinks: by 25 cm of mean joint distance the frame counts
as failed and the character is re-seeded (on those 12 clips 80 % of the frames were tracked, and
41 % of the clip that floated 31 cm).

:func:`ground_to_floor` moves a window's poses up or down, all by the same height, so that the
window's floor level (a low quantile of its frames' lowest points, over the frames with a
detection: in half a second someone on their feet touches the floor) lies on the floor, z = 0
of the world. The estimator does it to every window it tracks (the final one, and those the
guidance simulates); ``EstimatorConfig.ground`` turns it off. Tried and not kept: moving along
the lines of sight instead (which keeps the image positions: the depth the floor would resolve)
put the root 0.4 to 1.1 m farther from the truth and tracked fewer frames (see the README).
"""

from __future__ import annotations

import numpy as np


def ground_to_floor(qpos: np.ndarray, lowest: np.ndarray, use: np.ndarray | None = None,
                    quantile: float = 0.2) -> np.ndarray:
    """(N, nq) world qpos (free root first, z up), (N,) height of each pose's lowest point (m),
    (N,) bool frames whose lowest point counts (default all) -> (N, nq), every frame moved up or
    down by the same height so that the ``quantile`` of the counted frames' lowest points is 0.
    Unchanged when no counted frame has a finite height."""
    if not 0.0 <= quantile <= 1.0:
        raise ValueError(f'quantile must be within 0..1, got {quantile}')
    q = np.array(qpos, dtype=np.float64, copy=True)
    low = np.asarray(lowest, dtype=np.float64)
    use = np.ones(len(q), bool) if use is None else np.asarray(use, bool)
    use = use & np.isfinite(low)
    if use.any():
        q[:, 2] -= float(np.quantile(low[use], quantile))
    return q


def ground_frames(qpos: np.ndarray, lowest: np.ndarray, band: float) -> np.ndarray:
    """(N, nq) world qpos, (N,) height of each pose's lowest point (m) -> (N, nq), each frame whose
    lowest point is within ``band`` of the floor (or under it) moved up or down onto it, and the
    frames above the band (in the air: a jump, a step up) moved as their neighbours on the floor
    are (linearly in between, held at the ends), so that a flight keeps its arc. What
    :func:`ground_to_floor` leaves: one height per window puts a window on the floor, but its
    frames still float and sink about it by the estimate's depth noise, and the character, which
    cannot follow a floating reference, hops or loses its balance. Unchanged when no frame is
    within the band, or ``band`` <= 0."""
    q = np.array(qpos, dtype=np.float64, copy=True)
    low = np.asarray(lowest, dtype=np.float64)
    near = np.isfinite(low) & (low < band)
    if band <= 0 or not near.any():
        return q
    t = np.arange(len(q))
    q[:, 2] -= np.interp(t, t[near], low[near])
    return q


class StanceFeet:
    """Levelling the soles of a kinematic window's standing feet (mujoco kinematics).

    COCO-17 keypoints have no heel or toe: a foot's pitch is the networks' guess, and on
    validation the guessed feet stood toes-down where the truth's were flat. A foot that stands
    (its sole within ``max_height`` of the floor, its ankle slower than ``max_speed`` across the
    floor) gets its ankle's pitch hinge turned, by ``weight`` of the way, toward a sole parallel
    to the floor, and its toe hinge straightened by the same share; the ankle joint stays where
    it is. ``model``: the humanoid's ``mujoco.MjModel``.
    """

    def __init__(self, model, max_height: float = 0.03, max_speed: float = 0.25):
        import mujoco
        from physguide_physics.humanoid import LowestPoint
        self._mj = mujoco
        self.model, self.data = model, mujoco.MjData(model)
        self.max_height, self.max_speed = float(max_height), float(max_speed)
        name = lambda kind, n: mujoco.mj_name2id(model, kind, n)  # noqa: E731
        J, B, G = mujoco.mjtObj.mjOBJ_JOINT, mujoco.mjtObj.mjOBJ_BODY, mujoco.mjtObj.mjOBJ_GEOM
        self.feet = []
        for side in ('left', 'right'):
            self.feet.append({'ankle': name(B, f'{side}_ankle'),
                              'pitch': int(model.jnt_qposadr[name(J, f'{side}_ankle_y')]),
                              'pitch_range': model.jnt_range[name(J, f'{side}_ankle_y')].copy(),
                              'toe': int(model.jnt_qposadr[name(J, f'{side}_foot_y')]),
                              'lowest': LowestPoint(model, [name(G, f'{side}_ankle_geom'),
                                                            name(G, f'{side}_foot_geom')])})

    def _pitch(self, q: np.ndarray, foot: dict) -> float:
        """The sole's pitch (rad, toes down positive) and, as a side effect, the kinematics of q."""
        self.data.qpos[:] = q
        self._mj.mj_kinematics(self.model, self.data)
        return float(np.arcsin(np.clip(-self.data.xmat[foot['ankle']][6], -1.0, 1.0)))

    def standing(self, qpos: np.ndarray, fps: float) -> np.ndarray:
        """(N, 2) bool: the feet that stand, per frame."""
        n = len(qpos)
        low, pos = np.empty((n, 2)), np.empty((n, 2, 2))
        for f in range(n):
            self.data.qpos[:] = qpos[f]
            self._mj.mj_kinematics(self.model, self.data)
            for k, foot in enumerate(self.feet):
                low[f, k] = foot['lowest'](self.data)
                pos[f, k] = self.data.xpos[foot['ankle']][:2]
        speed = (np.linalg.norm(np.gradient(pos, axis=0), axis=-1) * fps if n > 1
                 else np.zeros((n, 2)))
        return (low < self.max_height) & (speed < self.max_speed)

    def __call__(self, qpos: np.ndarray, fps: float = 30.0, weight: float = 1.0,
                 frames: slice | None = None) -> np.ndarray:
        """(N, nq) world qpos -> the same with the standing feet of ``frames`` (default all)
        levelled by ``weight`` (0..1); standing is judged over all N frames."""
        if not 0.0 <= weight <= 1.0:
            raise ValueError(f'weight must be within 0..1, got {weight}')
        q = np.array(qpos, dtype=np.float64, copy=True)
        if weight == 0.0 or not len(q):
            return q
        stand = self.standing(q, fps)
        idx = np.arange(len(q))[frames if frames is not None else slice(None)]
        for f in idx:
            for k, foot in enumerate(self.feet):
                if not stand[f, k]:
                    continue
                q[f, foot['toe']] *= 1.0 - weight
                p = self._pitch(q[f], foot)
                target = (1.0 - weight) * p
                lo, hi = foot['pitch_range']
                for it in range(2):                      # Newton steps on the pitch hinge
                    if it:
                        p = self._pitch(q[f], foot)
                    step = q[f].copy()
                    step[foot['pitch']] += 1e-3
                    slope = (self._pitch(step, foot) - p) / 1e-3
                    if abs(slope) < 1e-3:
                        break
                    q[f, foot['pitch']] = float(np.clip(q[f, foot['pitch']] - (p - target) / slope, lo, hi))
        return q
