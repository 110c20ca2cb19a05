"""Retargeting of canonical joint positions onto the humanoid (ROS-free).

Per frame, damped least squares on MuJoCo site Jacobians moves the humanoid's
joint sites onto the target positions: dq = (J^T J + lambda I)^-1 J^T e, applied
with ``mj_integratePos`` (so the free root stays a unit quaternion), hinge angles
clipped to their ranges after each iteration, warm-started from the previous
frame. After the clip is solved, one vertical shift puts the stance foot's sole
on z = 0 (the median lowest sole point over frames where a foot is still). Before that,
a tilted capture floor (common: the feet in stance rise or sink by centimetres across the
capture volume) is levelled by fitting a plane to the stance feet of the targets and
shearing the targets onto z = 0 (slope at most ``max_floor_slope``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .humanoid import Humanoid, LowestPoint
from .rotations import matrix_to_6d
from .skeleton import JOINTS, PARENTS

FOOT_GEOMS = (('left_ankle_geom', 'left_foot_geom'), ('right_ankle_geom', 'right_foot_geom'))


@dataclass(frozen=True)
class IKConfig:
    """Settings of :func:`retarget`."""

    damping: float = 1e-3          #: lambda of the damped least squares
    posture: float = 3e-4          #: weight pulling hinge angles toward the rest pose (m^2 / rad^2)
    restart_error: float = 0.02    #: re-solve a frame from the rest pose when its mean error exceeds this (m)
    iterations: int = 12           #: per frame after the first
    first_iterations: int = 200    #: for the first frame (from the rest pose)
    tolerance: float = 1e-4        #: stop a frame when the position update is below this (m)
    contact_height: float = 0.03   #: a foot is in contact when its sole is lower than this (m) ...
    contact_depth: float = 0.06    #: ... and not deeper than this below the floor (m): a still foot further
                                   #: down stands on a lower surface the flat floor does not model (terrain,
                                   #: steps, a playground: the floor is the level the feet stand on most)
    contact_speed: float = 0.25    #: ... and it moves slower than this horizontally (m/s)
    max_floor_slope: float = 0.03  #: steepest capture-floor tilt corrected (rise per metre)


@dataclass
class RetargetResult:
    """Retargeted motion at the input rate."""

    qpos: np.ndarray              #: (F, nq) humanoid generalized coordinates
    joints: np.ndarray            #: (F, 24, 3) humanoid joint positions (sites), world, m
    rotations_6d: np.ndarray      #: (F, 24, 6) joint rotations relative to the parent body (root: world)
    contacts: np.ndarray          #: (F, 2) bool, left and right foot in contact
    sole_height: np.ndarray       #: (F, 2) lowest sole point of each foot (m)
    error: np.ndarray             #: (F, 24) distance humanoid joint to target (m)
    floor_shift: float            #: vertical shift applied to put the stance foot on z = 0 (m)
    floor_plane: tuple = (0.0, 0.0, 0.0)   #: levelled capture floor z = a + b x + c y of the targets
    targets: np.ndarray | None = None      #: (F, 24, 3) the targets after levelling and the shift
    below_floor: float = 0.0               #: share of the frames in which a still foot stands deeper than
                                           #: ``contact_depth`` below the floor (not labelled a contact)


class Retargeter:
    """Reusable IK solver for one humanoid (builds the MuJoCo model once)."""

    def __init__(self, humanoid: Humanoid, config: IKConfig = IKConfig()):
        import mujoco
        self._mj = mujoco
        self.humanoid = humanoid
        self.config = config
        self.model = humanoid.model()
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.site_ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, f'site_{j}') for j in JOINTS]
        self.body_ids = {j: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, j) for j in JOINTS}
        self.foot_geoms = [[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, g) for g in pair] for pair in FOOT_GEOMS]
        self._soles = [LowestPoint(m, geoms) for geoms in self.foot_geoms]
        lim = m.jnt_range[1:]                       # hinges (joint 0 is the free root)
        self._lo, self._hi = lim[:, 0], lim[:, 1]
        self._jacp = np.zeros((3, m.nv))

    def _site_positions(self) -> np.ndarray:
        return self.data.site_xpos[self.site_ids]

    def solve_frame(self, target: np.ndarray, q0: np.ndarray, iterations: int) -> np.ndarray:
        """IK for one frame of (24, 3) targets from ``q0``; returns qpos.

        Minimises sum |site - target|^2 + posture * |hinges - rest|^2 by damped Gauss-Newton
        steps; the posture term settles what positions leave free (twist about a straight limb).
        """
        mj, m, d = self._mj, self.model, self.data
        d.qpos[:] = q0
        cfg = self.config
        reg = np.full(m.nv, cfg.damping)
        reg[6:] += cfg.posture
        reg = np.diag(reg)
        jac = np.zeros((3 * len(JOINTS), m.nv))
        pull = np.zeros(m.nv)
        for _ in range(iterations):
            mj.mj_kinematics(m, d)
            mj.mj_comPos(m, d)
            err = (target - self._site_positions()).ravel()
            for k, sid in enumerate(self.site_ids):
                mj.mj_jacSite(m, d, self._jacp, None, sid)
                jac[3 * k:3 * k + 3] = self._jacp
            pull[6:] = -cfg.posture * d.qpos[7:]          # rest angles are zero
            jtj, rhs = jac.T @ jac + reg, jac.T @ err + pull
            dq = np.linalg.solve(jtj, rhs)
            # active set: hinges at a limit that the step pushes further out are held, and the
            # step is solved again for the others (plain clipping stalls against limits)
            hinge = d.qpos[7:]
            held = ((hinge <= self._lo + 1e-9) & (dq[6:] < 0)) | ((hinge >= self._hi - 1e-9) & (dq[6:] > 0))
            if held.any():
                free = np.concatenate([np.ones(6, bool), ~held])
                dq = np.zeros(m.nv)
                dq[free] = np.linalg.solve(jtj[np.ix_(free, free)], rhs[free])
            mj.mj_integratePos(m, d.qpos, dq, 1.0)
            d.qpos[7:] = np.clip(d.qpos[7:], self._lo, self._hi)
            if np.max(np.abs(dq)) < cfg.tolerance:
                break
        return d.qpos.copy()

    def frame_error(self, target: np.ndarray, q: np.ndarray) -> float:
        """Mean distance (m) between the humanoid's joint sites at ``q`` and ``target``."""
        self.data.qpos[:] = q
        self._mj.mj_kinematics(self.model, self.data)
        return float(np.linalg.norm(self._site_positions() - target, axis=1).mean())

    def initial_qpos(self, target: np.ndarray) -> np.ndarray:
        """Rest pose placed at the target pelvis, turned to face the target's heading."""
        q = self.humanoid.rest_qpos()
        q[:3] = target[0]
        lat = target[JOINTS.index('left_hip')] - target[JOINTS.index('right_hip')]
        yaw = np.arctan2(lat[1], lat[0]) - np.pi / 2
        q[3:7] = [np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]
        return q

    def retarget(self, targets: np.ndarray, fps: float) -> RetargetResult:
        """Retarget (F, 24, 3) target positions (m, z up) sampled at ``fps``."""
        targets, plane = level_floor(np.asarray(targets, dtype=np.float64), fps, self.config)
        n = targets.shape[0]
        nq = self.model.nq
        qpos = np.empty((n, nq))
        q = self.initial_qpos(targets[0])
        cfg = self.config
        self.restarts = 0
        for f in range(n):
            iters = cfg.first_iterations if f == 0 else cfg.iterations
            q = self.solve_frame(targets[f], q, iters)
            if f and self.frame_error(targets[f], q) > cfg.restart_error:
                fresh = self.solve_frame(targets[f], self.initial_qpos(targets[f]), cfg.first_iterations)
                if self.frame_error(targets[f], fresh) < self.frame_error(targets[f], q):
                    q = fresh
                    self.restarts += 1
            qpos[f] = q
        joints, rot6, soles = self._evaluate(qpos)
        shift = _floor_shift(soles, fps, self.config)
        qpos[:, 2] -= shift
        joints[..., 2] -= shift
        soles -= shift
        contacts, below = _contact_labels(soles, joints, fps, self.config)
        targets = targets - np.array([0.0, 0.0, shift])
        error = np.linalg.norm(joints - targets, axis=-1)
        return RetargetResult(qpos, joints, rot6, contacts, soles, error, float(shift), plane, targets,
                              float(below.any(axis=1).mean()) if len(below) else 0.0)

    def _evaluate(self, qpos: np.ndarray):
        mj, m, d = self._mj, self.model, self.data
        n = qpos.shape[0]
        joints = np.empty((n, len(JOINTS), 3))
        rot6 = np.empty((n, len(JOINTS), 6))
        soles = np.empty((n, 2))
        for f in range(n):
            d.qpos[:] = qpos[f]
            mj.mj_kinematics(m, d)
            joints[f] = self._site_positions()
            rot6[f] = local_rotations_6d(self, d)
            for side, sole in enumerate(self._soles):
                soles[f, side] = sole(d)
        return joints, rot6, soles

    def kinematics(self, qpos: np.ndarray) -> np.ndarray:
        """(F, 24, 3) joint site positions for (F, nq) qpos."""
        return self._evaluate(np.atleast_2d(qpos))[0]


def local_rotations_6d(solver: Retargeter, data) -> np.ndarray:
    """(24, 6) rotation of each canonical joint's body relative to its parent (the root's is
    world); the hands, which are sites, get the identity."""
    out = np.empty((len(JOINTS), 6))
    xmat = data.xmat.reshape(-1, 3, 3)
    for i, j in enumerate(JOINTS):
        if j.endswith('_hand'):
            out[i] = [1, 0, 0, 0, 1, 0]
            continue
        r = xmat[solver.body_ids[j]]
        if PARENTS[i] >= 0:
            r = xmat[solver.body_ids[JOINTS[PARENTS[i]]]].T @ r
        out[i] = matrix_to_6d(r)
    return out


def _horizontal_speed(points: np.ndarray, fps: float) -> np.ndarray:
    v = np.gradient(points[..., :2], axis=0) * fps if len(points) > 1 else np.zeros_like(points[..., :2])
    return np.linalg.norm(v, axis=-1)


def level_floor(targets: np.ndarray, fps: float, cfg: IKConfig) -> tuple[np.ndarray, tuple]:
    """Shear (F, 24, 3) targets so that a plane fitted to the stance feet becomes horizontal.

    Stance samples: for each frame, the lower of the two feet (the lower of its ankle and toe
    joints) when it moves slower than ``contact_speed``. The plane's constant is kept (the
    height is settled later on the humanoid's soles); only its slope is removed, and only
    when the samples span at least a metre.
    """
    n = targets.shape[0]
    if n < 3:
        return targets, (0.0, 0.0, 0.0)
    pts, speeds = [], []
    for ankle, toe in (('left_ankle', 'left_foot'), ('right_ankle', 'right_foot')):
        a, t = targets[:, JOINTS.index(ankle)], targets[:, JOINTS.index(toe)]
        low = np.where((a[:, 2] < t[:, 2])[:, None], a, t)
        pts.append(low)
        speeds.append(np.linalg.norm(np.gradient(low, axis=0) * fps, axis=-1))
    pts, speeds = np.stack(pts, 1), np.stack(speeds, 1)          # (F, 2, 3), (F, 2)
    lower = np.argmin(pts[..., 2], axis=1)
    sample = pts[np.arange(n), lower]
    still = speeds[np.arange(n), lower] < cfg.contact_speed
    sample = sample[still]
    if len(sample) < 10:
        return targets, (0.0, 0.0, 0.0)
    # slopes only along horizontal directions the stance feet span by at least a metre (the
    # few decimetres between the two feet say nothing about the floor)
    center = sample[:, :2].mean(axis=0)
    _, _, axes = np.linalg.svd(sample[:, :2] - center, full_matrices=False)
    proj = (sample[:, :2] - center) @ axes.T
    use = [k for k in range(2) if np.ptp(proj[:, k]) >= 1.0]
    if not use:
        return targets, (0.0, 0.0, 0.0)
    # trimmed least squares: still feet in the air (the top of a hop) are not floor
    keep = sample[:, 2] <= np.percentile(sample[:, 2], 20) + 0.05
    for _ in range(3):
        design = np.column_stack([np.ones(keep.sum()), proj[keep][:, use]])
        coef, *_ = np.linalg.lstsq(design, sample[keep, 2], rcond=None)
        resid = sample[:, 2] - np.column_stack([np.ones(len(sample)), proj[:, use]]) @ coef
        keep = np.abs(resid) < 0.02
        if keep.sum() < 10:
            return targets, (0.0, 0.0, 0.0)
    grad = np.zeros(2)
    for k, g in zip(use, coef[1:]):
        grad += g * axes[k]                        # slope vector in world x, y
    b, c = np.clip(grad, -cfg.max_floor_slope, cfg.max_floor_slope)
    coef = np.array([coef[0] - grad @ center, b, c])
    out = targets.copy()
    out[..., 2] -= b * targets[..., 0] + c * targets[..., 1]
    return out, (float(coef[0]), float(b), float(c))


def _floor_shift(soles: np.ndarray, fps: float, cfg: IKConfig) -> float:
    """Floor height under the humanoid: the median of the lower sole over frames where that
    foot is still vertically (stance)."""
    lower = np.argmin(soles, axis=1)
    lowest = soles[np.arange(len(soles)), lower]
    if len(soles) < 2:
        return float(lowest[0])
    vz = np.abs(np.gradient(soles, axis=0) * fps)[np.arange(len(soles)), lower]
    still = vz < cfg.contact_speed
    return float(np.median(lowest[still] if still.any() else lowest))


def _contact_labels(soles: np.ndarray, joints: np.ndarray, fps: float, cfg: IKConfig):
    """(F, 2) foot contact with the floor from sole height and horizontal speed of the ankle and
    toe joints, and (F, 2) still feet deeper than ``contact_depth`` below it (on another surface:
    not a floor contact, or the physics metrics would score a flat floor's character against a
    foot half a metre under it)."""
    still = np.zeros(soles.shape, dtype=bool)
    for side, (ankle, toe) in enumerate((('left_ankle', 'left_foot'), ('right_ankle', 'right_foot'))):
        speed = np.minimum(_horizontal_speed(joints[:, JOINTS.index(ankle)], fps),
                           _horizontal_speed(joints[:, JOINTS.index(toe)], fps))
        still[:, side] = speed < cfg.contact_speed
    below = still & (soles < -cfg.contact_depth)
    return still & (soles < cfg.contact_height) & ~below, below
