"""The mirror image of a window: observations, motion and condition reflected left to right.

Reflecting the image about its vertical line through the principal point (normalized image x ->
-x) turns a person into their mirror twin, whose motion is as plausible as theirs: left and right
keypoints and bodies trade places, and every rotation R becomes M R M' with M and M' the
reflections of the two frames it maps between (the camera's x axis, the humanoid's lateral y
axis). The humanoid is built mirror-symmetric (:mod:`physguide_physics.humanoid`: the right side's
offsets and hinge axes mirror the left's), so the twin of a pose is a pose of the same body, and
in the representation of :mod:`.motion` the reflection is a signed permutation of the values:
exact, and its own inverse (``test_mirror.py``).

The estimator can run its networks on a window and on its mirror image and average the two
answers (``SamplerConfig.mirror``), an ensemble of two that costs two network calls instead of
one; pose estimators have long averaged over a horizontally flipped input at test time (Pavllo
et al. 2019, VideoPose3D, "test-time augmentation"; Newell et al. 2016 for 2D heatmaps).
"""

from __future__ import annotations

import numpy as np

from physguide_physics.rotations import sixd_to_matrix
from physguide_physics.skeleton import twin_name

from .features import FEATURE_DIM
from .guidance import GRADIENT, PRIOR
from .keypoints import COCO17
from .motion import HINGED_BODIES, LOCAL_ROT, MOTION_DIM, ROOT_ROT

#: pelvis orientations of the two answers this far apart (degrees) or nearer are averaged; from
#: :data:`APART_DEG` on, the more confident answer alone is kept (in between: a ramp)
AGREE_DEG = 30.0
APART_DEG = 60.0

#: COCO-17 index of each keypoint's mirror twin (the nose its own, left and right swapped).
COCO_MIRROR = np.array([COCO17.index(twin_name(k)) for k in COCO17])
#: Index in :data:`.motion.HINGED_BODIES` of each body's twin.
BODY_MIRROR = np.array([HINGED_BODIES.index(twin_name(b)) for b in HINGED_BODIES])
_CAMERA = np.array([-1.0, 1.0, 1.0])      # the camera's reflection: its x axis (image right) turns
_BODY = np.array([1.0, -1.0, 1.0])        # the humanoid's: its y axis (its left)


def _sixd_signs(rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """Signs of the 6D values (first two columns, column-major) of diag(rows) R diag(cols)."""
    return np.concatenate([rows * cols[0], rows * cols[1]])


_ROOT_SIGNS = _sixd_signs(_CAMERA, _BODY)   # the pelvis: body frame -> camera frame
_LOCAL_SIGNS = _sixd_signs(_BODY, _BODY)    # a hinged body: its frame -> its parent's


def mirror_motion(x: np.ndarray) -> np.ndarray:
    """(..., 136) motion (:mod:`.motion`, not normalized) -> its mirror twin's."""
    x = np.asarray(x, dtype=np.float64)
    if x.shape[-1] != MOTION_DIM:
        raise ValueError(f'motion must have {MOTION_DIM} values per frame, got {x.shape}')
    out = x.copy()
    out[..., 0] = -x[..., 0]                                   # X / Z; Y / Z, log Z and the scale stay
    out[..., ROOT_ROT] = x[..., ROOT_ROT] * _ROOT_SIGNS
    local = x[..., LOCAL_ROT].reshape(x.shape[:-1] + (len(HINGED_BODIES), 6))
    out[..., LOCAL_ROT] = (local[..., BODY_MIRROR, :] * _LOCAL_SIGNS).reshape(x.shape[:-1] + (-1,))
    return out


def mirror_features(features: np.ndarray) -> np.ndarray:
    """(H, 56) observation features (:func:`.features.observation_features`) -> those of the mirror
    image: each keypoint's box-relative x negated and the pairs swapped, their confidences swapped,
    the box centre's x negated (its size, the valid flag and the body scale stay)."""
    f = np.asarray(features, dtype=np.float64)
    if f.ndim != 2 or f.shape[1] != FEATURE_DIM:
        raise ValueError(f'features must be (H, {FEATURE_DIM}), got {f.shape}')
    out = f.copy()
    out[:, 0:34] = (f[:, 0:34].reshape(-1, 17, 2)[:, COCO_MIRROR] * np.array([-1.0, 1.0])).reshape(-1, 34)
    out[:, 34:51] = f[:, 34:51][:, COCO_MIRROR]
    out[:, 51] = -f[:, 51]
    return out


def mirror_keypoints_3d(landmarks: np.ndarray | None) -> np.ndarray | None:
    """(H, 17, 4) detector 3D keypoints (camera axes, hip-centred; NaN where none) -> the mirror
    image's (x negated, the pairs swapped); None stays None."""
    if landmarks is None:
        return None
    lm = np.asarray(landmarks, dtype=np.float64)[:, COCO_MIRROR].copy()
    lm[..., 0] = -lm[..., 0]
    return lm


def mirror_gradient(gradient: np.ndarray) -> np.ndarray:
    """(H, 51) reprojection gradient (:func:`.guidance.reprojection_gradient`: per keypoint d/dx,
    d/dy, d/dz in the camera frame) -> the mirror image's: the pairs swapped, d/dx negated."""
    g = np.asarray(gradient, dtype=np.float64).reshape(len(gradient), 17, 3)[:, COCO_MIRROR].copy()
    g[..., 0] = -g[..., 0]
    return g.reshape(len(g), -1)


def mirror_condition(condition: np.ndarray, normalize, denormalize) -> np.ndarray:
    """(H, C) denoiser condition (:func:`.guidance.condition`) -> the mirror image's; the encoder
    mean in it is normalized, so it goes through ``denormalize`` and ``normalize``."""
    c = np.asarray(condition, dtype=np.float64)
    out = c.copy()
    out[:, :FEATURE_DIM] = mirror_features(c[:, :FEATURE_DIM])
    out[:, PRIOR] = normalize(mirror_motion(denormalize(c[:, PRIOR])))
    out[:, GRADIENT] = mirror_gradient(c[:, GRADIENT])
    return out


def mirror_blend(x: np.ndarray, x_twin: np.ndarray, sigma: np.ndarray, sigma_twin: np.ndarray,
                 agree_deg: float = AGREE_DEG, apart_deg: float = APART_DEG) -> np.ndarray:
    """(H,) weight of ``x`` per frame in the blend with ``x_twin`` (the mirror image's answer
    reflected back; both (H, 136), not normalized, with their standard deviations): 0.5 where the
    two put the pelvis within ``agree_deg`` of each other; where they are ``apart_deg`` or more
    apart (one image does not say which way the body faces, and the average of a body turned one
    way and the other is neither), the answer with the smaller standard deviation of its pelvis
    orientation gets it all; a linear ramp in between. The choice is the same whichever of the two
    images is given first, so the blend stays mirror-symmetric."""
    a, b = sixd_to_matrix(x[:, ROOT_ROT]), sixd_to_matrix(x_twin[:, ROOT_ROT])
    cos = (np.einsum('nij,nij->n', a, b) - 1.0) / 2.0            # trace(A^T B) = 1 + 2 cos(angle)
    angle = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
    apart = np.clip((angle - agree_deg) / max(apart_deg - agree_deg, 1e-9), 0.0, 1.0)
    pick = np.where(np.mean(sigma[:, ROOT_ROT], axis=1) <= np.mean(sigma_twin[:, ROOT_ROT], axis=1), 1.0, 0.0)
    return 0.5 + apart * (pick - 0.5)
