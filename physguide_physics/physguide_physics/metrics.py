"""Motion metrics shared by every benchmark (ROS-free, numpy).

Conventions: joint positions are (F, J, 3) arrays in metres in a z-up world with the floor
at z = 0; results are in millimetres where they are lengths (mm/frame for e_s, mm/frame^2
for the acceleration error, mm per frame for foot skating) unless stated.
"""

from __future__ import annotations

import numpy as np


def mpjpe(pred: np.ndarray, gt: np.ndarray) -> float:
    """Mean per-joint position error (mm): mean Euclidean distance over frames and joints.

    Computed on the positions as given (no root alignment), as in Human3.6M practice when both
    are in one frame (Ionescu et al. 2014).
    """
    return float(np.linalg.norm(np.asarray(pred) - np.asarray(gt), axis=-1).mean() * 1000.0)


def procrustes_align(pred: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """``pred`` (J, 3) aligned to ``gt`` by the similarity transform (rotation, scale,
    translation) that minimises the squared error (Umeyama 1991)."""
    mu_p, mu_g = pred.mean(axis=0), gt.mean(axis=0)
    p, g = pred - mu_p, gt - mu_g
    u, s, vt = np.linalg.svd(p.T @ g)
    d = np.sign(np.linalg.det(u @ vt))
    corr = np.diag([1.0, 1.0, d])
    rot = u @ corr @ vt
    scale = np.trace(np.diag(s) @ corr) / max(np.sum(p ** 2), 1e-12)
    return scale * p @ rot + mu_g


def pa_mpjpe(pred: np.ndarray, gt: np.ndarray) -> float:
    """MPJPE (mm) after aligning each frame with Procrustes analysis (rotation, scale,
    translation); the standard PA-MPJPE of Human3.6M protocol 2."""
    pred, gt = np.asarray(pred, float), np.asarray(gt, float)
    aligned = np.stack([procrustes_align(p, g) for p, g in zip(pred, gt)])
    return mpjpe(aligned, gt)


def smoothness_error(pred: np.ndarray, gt: np.ndarray) -> tuple[float, float]:
    """e_s and sigma_s of PhysCap (Shimada et al. 2020): the deviation of the joint velocity
    magnitudes from the ground truth's, |‖Δp_pred‖ - ‖Δp_gt‖| per joint and frame (mm/frame);
    returns its mean and standard deviation."""
    vp = np.linalg.norm(np.diff(np.asarray(pred), axis=0), axis=-1)
    vg = np.linalg.norm(np.diff(np.asarray(gt), axis=0), axis=-1)
    dev = np.abs(vp - vg) * 1000.0
    return float(dev.mean()), float(dev.std())


def acceleration_error(pred: np.ndarray, gt: np.ndarray) -> float:
    """Mean distance between predicted and true joint accelerations (second differences),
    mm/frame^2 (Kanazawa et al. 2019, HMMR)."""
    ap = np.diff(np.asarray(pred), n=2, axis=0)
    ag = np.diff(np.asarray(gt), n=2, axis=0)
    return float(np.linalg.norm(ap - ag, axis=-1).mean() * 1000.0)


def foot_height_error(pred_feet: np.ndarray, gt_feet: np.ndarray) -> float:
    """e_{f,z} of Xie et al. 2021: mean absolute error of the feet's height (z), mm.
    Arguments are (F, K, 3) foot joint positions."""
    return float(np.abs(np.asarray(pred_feet)[..., 2] - np.asarray(gt_feet)[..., 2]).mean() * 1000.0)


def foot_skating(feet: np.ndarray, contact: np.ndarray) -> float:
    """Mean horizontal displacement of a foot between consecutive frames in which it is in
    contact (mm per frame); 0 when no foot is in contact twice in a row.
    feet: (F, K, 3); contact: (F, K) bool."""
    feet = np.asarray(feet)
    contact = np.asarray(contact, bool)
    both = contact[1:] & contact[:-1]
    if not both.any():
        return 0.0
    step = np.linalg.norm(np.diff(feet[..., :2], axis=0), axis=-1)
    return float(step[both].mean() * 1000.0)


def ground_penetration(lowest: np.ndarray) -> float:
    """Mean depth below the floor of the lowest body point over frames where it is below
    (mm); ``lowest`` is the per-frame minimum height (F,). 0 when never below."""
    lowest = np.asarray(lowest, float)
    below = lowest < 0
    return float(-lowest[below].mean() * 1000.0) if below.any() else 0.0


def max_penetration(lowest: np.ndarray) -> float:
    """Deepest point below the floor over the clip (mm), 0 when never below."""
    return float(max(0.0, -float(np.min(lowest))) * 1000.0)


def stance_ankle_error(ankle_z: np.ndarray, gt_ankle_z: np.ndarray, contact: np.ndarray) -> float:
    """Gait: mean absolute error of the ankle joints' height during the ground truth's stance
    (mm). ankle_z, gt_ankle_z: (F, 2) left and right ankle heights (m); contact: (F, 2) bool,
    the ground truth's foot contacts. A crouched or tiptoe gait whose toes touch the floor reads
    clean on floating but not here. NaN without stance frames."""
    c = np.asarray(contact, bool)
    if not c.any():
        return float('nan')
    d = np.abs(np.asarray(ankle_z, float) - np.asarray(gt_ankle_z, float))
    return float(d[c].mean() * 1000.0)


def floating(lowest: np.ndarray, contact: np.ndarray) -> float:
    """Mean height of the lowest body point above the floor over frames in which a contact is
    labelled (mm): a body said to touch the floor should have a point at z = 0.
    lowest: (F,); contact: (F,) or (F, K) bool (any contact counts)."""
    lowest = np.asarray(lowest, float)
    c = np.asarray(contact, bool)
    if c.ndim > 1:
        c = c.any(axis=1)
    if not c.any():
        return 0.0
    return float(np.maximum(lowest[c], 0.0).mean() * 1000.0)


def success_rate(success: np.ndarray) -> float:
    """Share of frames tracked successfully (0 to 1)."""
    s = np.asarray(success, bool)
    return float(s.mean()) if s.size else 0.0


def root_rotation_aligned_mpjpe(pred: np.ndarray, gt: np.ndarray, root_pred: np.ndarray,
                                root_gt: np.ndarray) -> float:
    """MPJPE (mm) of (F, J, 3) points after moving each frame's root (``root_*`` (F, 3)) to the
    origin and rotating the prediction about it onto the truth (Kabsch, no scale): the error of
    a posture whose place and heading are not asked for, as for a detector's hip-centred 3D."""
    p = np.asarray(pred, float) - np.asarray(root_pred, float)[:, None]
    g = np.asarray(gt, float) - np.asarray(root_gt, float)[:, None]
    from .rotations import kabsch
    out = np.empty_like(p)
    for f in range(len(p)):
        out[f] = p[f] @ kabsch(p[f], g[f])
    return mpjpe(out, g)
