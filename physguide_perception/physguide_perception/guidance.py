"""The denoiser's condition c_t (ROS-free, numpy): observation features, the encoder's mean (the
centre of the Gaussians the forward process noises toward, Eq. 10), the reprojection-error
gradient of the tracked joints (the paper's Eq. 12) and the tracking success mask.

Layout per frame: [features (:data:`~.features.FEATURE_DIM`), encoder mean (normalized motion,
:data:`~.motion.MOTION_DIM`), gradient (:data:`GRAD_DIM`), success (1)]. The paper's c_t has the
image features in place of ours and no encoder mean; without it a denoiser must re-estimate
from the observations what the encoder already knows, and at few steps it did so worse than the
encoder (measured, see the README's Evaluation).

Eq. 12 per frame h and COCO keypoint k with detection p (normalized image coordinates) and
weight w (its confidence, 0 where missing): for the tracked keypoint J = (X, Y, Z) in the camera
frame and r = (X / Z, Y / Z) - p,

    dL/dJ = 2 w (r_x / Z, r_y / Z, -(r_x X + r_y Y) / Z^2).

The vector is multiplied by Z and by :data:`GRAD_SCALE` (so a 0.05 normalized-coordinate miss
reads about 1) and clipped to +-:data:`GRAD_CLIP`. Frames that were not tracked successfully,
and every frame of a step without physics, get zeros; the mask is 1 where the tracker succeeded.
"""

from __future__ import annotations

import numpy as np

from .features import FEATURE_DIM
from .motion import MOTION_DIM

GRAD_SCALE = 10.0
GRAD_CLIP = 5.0
GRAD_DIM = 51
PRIOR = slice(FEATURE_DIM, FEATURE_DIM + MOTION_DIM)     #: where the encoder mean sits in c_t
GRADIENT = slice(PRIOR.stop, PRIOR.stop + GRAD_DIM)      #: where the reprojection gradient sits
CONDITION_DIM = GRADIENT.stop + 1                        #: ... and the success mask last


def reprojection_gradient(coco_cam: np.ndarray, keypoints_norm: np.ndarray) -> np.ndarray:
    """(N, 17, 3) tracked COCO sites in the camera frame, (N, 17, 3) detections (normalized x, y,
    weight) -> (N, 51) scaled gradient vectors."""
    j = np.asarray(coco_cam, dtype=np.float64)
    kp = np.asarray(keypoints_norm, dtype=np.float64)
    z = np.maximum(j[..., 2], 0.1)
    rx = j[..., 0] / z - kp[..., 0]
    ry = j[..., 1] / z - kp[..., 1]
    w = kp[..., 2]
    g = np.stack([2 * w * rx / z, 2 * w * ry / z, -2 * w * (rx * j[..., 0] + ry * j[..., 1]) / z ** 2], -1)
    g *= (z * GRAD_SCALE)[..., None]
    return np.clip(g, -GRAD_CLIP, GRAD_CLIP).reshape(len(j), GRAD_DIM)


def condition(features: np.ndarray, prior: np.ndarray, gradient: np.ndarray | None = None,
              success: np.ndarray | None = None) -> np.ndarray:
    """(H, 56) features, (H, 136) encoder mean (normalized) [+ (H, 51) gradient, (H,) success]
    -> (H, CONDITION_DIM) c_t.

    Without ``success`` (a step without physics) gradient and mask are zero; the gradient of
    frames that were not tracked successfully is zeroed.
    """
    feats = np.asarray(features, dtype=np.float64)
    out = np.zeros((len(feats), CONDITION_DIM))
    out[:, :FEATURE_DIM] = feats
    out[:, PRIOR] = prior
    if success is not None:
        ok = np.asarray(success, dtype=bool)
        if gradient is not None:
            out[:, GRADIENT] = np.where(ok[:, None], gradient, 0.0)
        out[:, -1] = ok
    return out
