"""Per-frame observation features of COCO-17 detections (ROS-free, numpy).

CLIFF-style (Li et al. 2022): the keypoints are normalized to the person's box, and the box's
place and size in the full image go in too, in normalized image coordinates (pixels minus the
principal point, over the focal length), so that the root's translation in the camera frame can
be recovered from them.

Per frame, :data:`FEATURE_DIM` = 56 values:

====== ===== ============================================================================
slice  size  meaning
====== ===== ============================================================================
0:34   34    keypoint k's (x, y): (normalized coordinate - box centre) / box size; 0 if unused
34:51  17    confidence (0 where the keypoint is missing, NaN or below ``min_confidence``)
51:54  3     box centre (bx, by) and log box size, normalized image coordinates
54     1     1 when the frame has a usable detection (at least ``min_keypoints`` keypoints)
55     1     known body scale minus 1 (height / 1.75 m - 1; the user states the height), which
             resolves the size / distance ambiguity of a monocular view
====== ===== ============================================================================

A frame without a usable detection is all zeros except the body scale.
"""

from __future__ import annotations

import numpy as np

from physguide_physics.camera import Camera

from .keypoints import MIN_CONFIDENCE

FEATURE_DIM = 56
#: Index of the usable-detection flag.
VALID = 54
MIN_KEYPOINTS = 4


def usable(keypoints: np.ndarray, min_confidence: float = MIN_CONFIDENCE,
           min_keypoints: int = MIN_KEYPOINTS) -> np.ndarray:
    """(F, 17, 3) -> (F, 17) bool: finite keypoints with enough confidence, in frames with enough."""
    kp = np.asarray(keypoints, dtype=np.float64)
    ok = np.isfinite(kp).all(axis=-1) & (np.nan_to_num(kp[..., 2]) >= min_confidence)
    ok &= (ok.sum(axis=-1) >= min_keypoints)[:, None]
    return ok


def observation_features(keypoints: np.ndarray, camera: Camera, body_scale: float = 1.0,
                         min_confidence: float = MIN_CONFIDENCE,
                         min_keypoints: int = MIN_KEYPOINTS) -> tuple[np.ndarray, np.ndarray]:
    """(F, 17, 3) pixel keypoints with confidence -> features (F, 56) and normalized keypoints
    (F, 17, 3): normalized image coordinates and a weight (the confidence, 0 where unused).
    ``body_scale``: the person's height / 1.75 m."""
    kp = np.asarray(keypoints, dtype=np.float64)
    if kp.ndim != 3 or kp.shape[1:] != (17, 3):
        raise ValueError(f'keypoints must be (F, 17, 3), got {kp.shape}')
    n = len(kp)
    ok = usable(kp, min_confidence, min_keypoints)
    uv = camera.normalize(np.nan_to_num(kp[..., :2]))
    w = np.where(ok, np.nan_to_num(kp[..., 2]), 0.0)
    feats = np.zeros((n, FEATURE_DIM))
    feats[:, 55] = body_scale - 1.0
    frames = ok.any(axis=1)
    for f in np.flatnonzero(frames):
        p = uv[f, ok[f]]
        lo, hi = p.min(axis=0), p.max(axis=0)
        centre = 0.5 * (lo + hi)
        size = max(float(np.max(hi - lo)) * 1.2, 1e-3)
        rel = (uv[f] - centre) / size
        rel[~ok[f]] = 0.0
        feats[f, 0:34] = rel.ravel()
        feats[f, 34:51] = w[f]
        feats[f, 51:53] = centre
        feats[f, 53] = np.log(size)
        feats[f, VALID] = 1.0
    norm = np.concatenate([np.where(ok[..., None], uv, 0.0), w[..., None]], axis=-1)
    return feats, norm


# --- the detector's own 3D (optional input of the encoder) -------------------------------------
#: Per-frame size of :func:`landmark_features`: 17 x (x, y, z), 17 confidences, a valid flag.
LANDMARK_DIM = 69
#: Index of the flag that says the frame has 3D keypoints.
LANDMARK_VALID = 68


def landmark_features(landmarks: np.ndarray | None, frames: int | None = None,
                      min_keypoints: int = MIN_KEYPOINTS) -> np.ndarray:
    """A detector's 3D keypoints (F, 17, 4): x, y, z in metres in the camera's axes with the origin
    midway between the hips, and confidence (physguide_msgs/Keypoints3D; NaN where there are none)
    -> (F, :data:`LANDMARK_DIM`) features: the coordinates (0 where missing), the confidences and
    a flag (1 when the frame has at least ``min_keypoints`` finite points). ``None``: ``frames``
    frames without 3D (all zeros), which is how the encoder runs on 2D alone."""
    if landmarks is None:
        if frames is None:
            raise ValueError('landmark_features(None) needs the number of frames')
        return np.zeros((frames, LANDMARK_DIM))
    lm = np.asarray(landmarks, dtype=np.float64)
    if lm.ndim != 3 or lm.shape[1:] != (17, 4):
        raise ValueError(f'3D keypoints must be (F, 17, 4), got {lm.shape}')
    ok = np.isfinite(lm).all(axis=-1)
    ok &= (ok.sum(axis=-1) >= min_keypoints)[:, None]
    out = np.zeros((len(lm), LANDMARK_DIM))
    out[:, :51] = np.where(ok[..., None], lm[..., :3], 0.0).reshape(len(lm), 51)
    out[:, 51:68] = np.where(ok, np.clip(np.nan_to_num(lm[..., 3]), 0.0, 1.0), 0.0)
    out[:, LANDMARK_VALID] = ok.any(axis=1)
    return out
