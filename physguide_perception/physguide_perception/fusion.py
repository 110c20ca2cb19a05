"""Fusing the detector's own 3D keypoints into the estimate (ROS-free; mujoco kinematics).

A detector such as MediaPipe Pose gives, beside its 2D keypoints, metric hip-centred 3D
keypoints in the camera's axes (``physguide_msgs/Keypoints3D``). The encoder takes them as an
optional input, but learns little from them; their errors and the estimator's are largely
independent (the detector's comes from one image and an average body, ours from a window of 2D
keypoints through a learned motion prior), so a blend of the two is better than either.
:func:`fuse_landmarks` blends them per body keypoint: for each frame with 3D keypoints the
target of each of the 12 body keypoints (shoulders, elbows, wrists, hips, knees, ankles),
relative to the midpoint of the hips, is

    target = ours + w * (detector - ours)        (camera axes; w = (weight, weight, depth_weight))

and the humanoid's pose is moved to it by a few Levenberg-Marquardt steps on its hinge angles
and root orientation (site Jacobians of mujoco), joint ranges kept. The detector's keypoints
say nothing of where the body is: the midpoint of the hips stays where the estimate put it
across the floor, and the body's height is set so that the lower ankle keeps its height (a
straightened leg lifts the body instead of pushing the foot through the floor).
The estimator applies it to each final window before smoothing and tracking, so the tracker
follows the fused motion and the output stays physically simulated. ``weight`` 0 turns it off;
the default was chosen on the validation split (see the README, Evaluation).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from physguide_physics.camera import Camera
from physguide_physics.rotations import kabsch, matrix_to_quat, quat_to_matrix, rotvec_to_matrix

#: COCO-17 indices of the body keypoints that are fused (face keypoints are left to the estimate).
BODY = list(range(5, 17))
HIPS = (11, 12)
ANKLES = (15, 16)
#: FusionConfig.orientation's choices
ORIENTATIONS = ('blend', 'ours', 'apart')


@dataclass(frozen=True)
class FusionConfig:
    """How the detector's 3D keypoints are blended into the estimate."""

    #: share of the detector's 3D in each body keypoint's target across the image (camera x and y)
    #: and in the body's turn (orientation 'apart'); 0: off, 1: theirs
    weight: float = 0.7
    #: the share along the camera's optical axis (camera z), where one image says least (the
    #: detector's depth is off most); the defaults were chosen on validation: see the README
    depth_weight: float = 0.45
    iterations: int = 3          #: Levenberg-Marquardt steps per frame
    damping: float = 1e-3        #: least damping (m^2 per rad^2): keeps badly determined angles put
    min_keypoints: int = 6       #: body keypoints with finite 3D a frame needs to be fused
    keep_ankle: bool = True      #: the lower ankle keeps its height (False: the hips' midpoint keeps its)
    #: the body's orientation: 'blend' (the targets carry theirs, solved with the articulation),
    #: 'ours' (their 3D first rotated onto ours, Kabsch over the fused keypoints: the articulation
    #: alone is blended) or 'apart' (as 'ours', then the body turned about the hips by ``weight``
    #: of the rotation from ours to theirs; the default, chosen on validation: see the README)
    orientation: str = 'apart'

    def validate(self) -> None:
        if not 0.0 <= self.weight <= 1.0:
            raise ValueError(f'fusion weight must be within 0..1, got {self.weight}')
        if not 0.0 <= self.depth_weight <= 1.0:
            raise ValueError(f'fusion depth weight must be within 0..1, got {self.depth_weight}')
        if self.iterations < 1 or self.damping <= 0:
            raise ValueError('fusion needs iterations >= 1 and damping > 0')
        if self.orientation not in ORIENTATIONS:
            raise ValueError(f'fusion orientation {self.orientation!r}: use one of {", ".join(ORIENTATIONS)}')


def _fraction(rot: np.ndarray, w: float) -> np.ndarray:
    """The rotation ``w`` of the way along ``rot`` (the same axis, ``w`` times the angle)."""
    q = matrix_to_quat(rot)                          # w >= 0: the angle within 0..pi
    v = q[1:]
    s = float(np.linalg.norm(v))
    if s < 1e-12:
        return np.eye(3)
    return rotvec_to_matrix(v / s * (2.0 * np.arctan2(s, q[0]) * w))


class LandmarkFusion:
    """:func:`fuse_landmarks` with the mujoco model and buffers of one humanoid kept."""

    def __init__(self, kinematics, config: FusionConfig = FusionConfig()):
        import mujoco
        config.validate()
        self._mj = mujoco
        self.cfg = config
        self.model = kinematics.model
        self.data = mujoco.MjData(self.model)
        self.sites = np.asarray(kinematics.coco_sites)
        m = self.model
        self._jacp = np.zeros((3, m.nv))
        limited = np.flatnonzero(m.jnt_limited.astype(bool) & (m.jnt_type == mujoco.mjtJoint.mjJNT_HINGE))
        self._lim_adr = m.jnt_qposadr[limited]
        self._lim_range = m.jnt_range[limited]

    def _sites(self, q):
        d, mj = self.data, self._mj
        d.qpos[:] = q
        mj.mj_kinematics(self.model, d)
        return d.site_xpos[self.sites].copy()

    def _jacobians(self, keys):
        mj, m, d = self._mj, self.model, self.data
        mj.mj_comPos(m, d)
        out = np.empty((len(keys), 3, m.nv))
        for i, k in enumerate(keys):
            mj.mj_jacSite(m, d, self._jacp, None, int(self.sites[k]))
            out[i] = self._jacp
        return out

    def frame(self, q: np.ndarray, landmarks: np.ndarray, camera: Camera) -> np.ndarray:
        """One pose (nq,) fused with one frame's 3D keypoints (17, 3 or 4; NaN: missing)."""
        cfg = self.cfg
        lm = np.asarray(landmarks, dtype=np.float64)[:, :3]
        keys = [k for k in BODY if np.isfinite(lm[k]).all()]
        if cfg.weight <= 0 or len(keys) < cfg.min_keypoints or not np.isfinite(lm[list(HIPS)]).all():
            return np.array(q, dtype=np.float64, copy=True)
        R = camera.rotation
        q = np.array(q, dtype=np.float64, copy=True)
        p = self._sites(q)
        hip0 = 0.5 * (p[HIPS[0]] + p[HIPS[1]])
        ankle0 = min(p[ANKLES[0], 2], p[ANKLES[1], 2])
        ours = (p - hip0) @ R.T                      # camera axes, hip-centred
        theirs = lm - 0.5 * (lm[HIPS[0]] + lm[HIPS[1]])
        turn = None
        if cfg.orientation != 'blend':               # their orientation left out of the targets
            M = kabsch(theirs[keys], ours[keys])     # theirs @ M ~ ours; M takes ours to theirs
            theirs = theirs @ M
            if cfg.orientation == 'apart':           # weight of it, in world axes
                turn = R.T @ _fraction(M, cfg.weight) @ R
        share = np.array([cfg.weight, cfg.weight, cfg.depth_weight])
        target = (ours[keys] + share * (theirs[keys] - ours[keys])) @ R   # back to world axes
        nv = self.model.nv
        lam = cfg.damping

        def residual(qq):
            p = self._sites(qq)
            return ((p[keys] - 0.5 * (p[HIPS[0]] + p[HIPS[1]])) - target).reshape(-1)
        r = residual(q)
        cost = float(r @ r)
        for _ in range(cfg.iterations):
            J = self._jacobians(keys + list(HIPS))        # at q (the sites of residual(q) are current)
            Jr = (J[:len(keys)] - 0.5 * (J[-2] + J[-1])[None]).reshape(-1, nv)
            Jr[:, :3] = 0.0                               # the root's position: where the estimate put it
            JtJ, Jtr = Jr.T @ Jr, Jr.T @ r
            for _ in range(6):                            # Levenberg-Marquardt: a step must lower the cost
                step = np.linalg.solve(JtJ + lam * np.eye(nv), -Jtr)
                trial = q.copy()
                self._mj.mj_integratePos(self.model, trial, step, 1.0)
                trial[self._lim_adr] = np.clip(trial[self._lim_adr], self._lim_range[:, 0], self._lim_range[:, 1])
                r_new = residual(trial)
                if float(r_new @ r_new) < cost:
                    q, r, cost = trial, r_new, float(r_new @ r_new)
                    lam = max(lam / 3.0, cfg.damping)
                    break
                lam *= 10.0
            else:
                break
            # the data is at q: its residual was the last kinematics computed (the Jacobians' state)
        if turn is not None:                         # the body turned about its hips' midpoint
            p = self._sites(q)
            hip = 0.5 * (p[HIPS[0]] + p[HIPS[1]])
            q[:3] = hip + turn @ (q[:3] - hip)
            q[3:7] = matrix_to_quat(turn @ quat_to_matrix(q[3:7]))
        p = self._sites(q)
        shift = hip0 - 0.5 * (p[HIPS[0]] + p[HIPS[1]])
        # the lower ankle keeps its height: a straighter or bent leg moves the body, not the foot
        # through the floor
        if cfg.keep_ankle:
            shift[2] = ankle0 - min(p[ANKLES[0], 2], p[ANKLES[1], 2])
        q[:3] += shift
        return q

    def __call__(self, qpos: np.ndarray, landmarks: np.ndarray | None, camera: Camera) -> np.ndarray:
        """(N, nq) world qpos, (N, 17, 3 or 4) 3D keypoints or None -> (N, nq) fused."""
        qpos = np.asarray(qpos, dtype=np.float64)
        if landmarks is None or self.cfg.weight <= 0:
            return qpos.copy()
        return np.stack([self.frame(q, lm, camera) for q, lm in zip(qpos, landmarks)])


def fuse_landmarks(qpos: np.ndarray, landmarks: np.ndarray | None, camera: Camera, kinematics,
                   config: FusionConfig = FusionConfig()) -> np.ndarray:
    """(N, nq) world qpos of a humanoid (``kinematics``: its :class:`~.motion.Kinematics`) and
    (N, 17, 3 or 4) the detector's 3D keypoints (metres, camera axes, hip-centred; NaN: none in
    that frame) -> (N, nq) the poses blended toward them (see the module docstring)."""
    return LandmarkFusion(kinematics, config)(qpos, landmarks, camera)


def fit_root_to_keypoints(qpos: np.ndarray, keypoints_norm: np.ndarray, camera: Camera, kinematics,
                          min_keypoints: int = 8, max_shift: float = 1.5) -> np.ndarray:
    """Each pose moved across the floor (world x and y; its height, and so its feet's, kept) to
    where its COCO-17 sites project best onto the detections of its frame.

    (N, nq) world qpos, (N, 17, 3) detections in normalized image coordinates with their weights
    (0: unused; :func:`~.features.observation_features`) -> (N, nq). The shift solves the
    weighted linear least squares of X + d_x = x (Z + d_z), Y + d_y = y (Z + d_z) over the sites
    (camera frame, d the shift seen from the camera); frames with fewer than ``min_keypoints``
    weighted keypoints are left as they are, and a shift is at most ``max_shift`` m.
    """
    q = np.array(qpos, dtype=np.float64, copy=True)
    kp = np.asarray(keypoints_norm, dtype=np.float64)
    R = camera.rotation
    ex, ey = R[:, 0], R[:, 1]                      # world x and y seen in the camera frame
    used = np.flatnonzero((kp[:, :, 2] > 0).sum(axis=1) >= min_keypoints)
    _, coco = kinematics(q[used])                  # the sites of every frame that is fitted, at once
    for f, sites in zip(used, coco):
        w = kp[f, :, 2]
        ok = w > 0
        P = camera.to_camera(sites)[ok]
        x, y, s = kp[f, ok, 0], kp[f, ok, 1], np.sqrt(w[ok])
        A = np.concatenate([np.stack([ex[0] - x * ex[2], ey[0] - x * ey[2]], -1),
                            np.stack([ex[1] - y * ex[2], ey[1] - y * ey[2]], -1)]) * np.concatenate([s, s])[:, None]
        b = np.concatenate([x * P[:, 2] - P[:, 0], y * P[:, 2] - P[:, 1]]) * np.concatenate([s, s])
        shift, *_ = np.linalg.lstsq(A, b, rcond=None)
        norm = float(np.linalg.norm(shift))
        if not np.isfinite(norm):
            continue
        if norm > max_shift:
            shift *= max_shift / norm
        q[f, :2] += shift
    return q
