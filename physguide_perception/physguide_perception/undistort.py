"""Undistortion of keypoints with a sensor_msgs/CameraInfo distortion model (ROS-free, numpy).

A detector reports keypoints in the distorted image; the estimator's camera is a pinhole. This
maps pixel coordinates to where an ideal pinhole with the same intrinsics K would see the same
rays, as OpenCV's ``cv2.undistortPoints(pts, K, D, P=K)`` does, for the models camera_info
names (REP 104 / image_pipeline):

* ``plumb_bob`` (and ``rational_polynomial``): radial k1, k2, k3 (k4, k5, k6 in the rational
  denominator) and tangential p1, p2, in OpenCV's order ``(k1, k2, p1, p2, k3[, k4, k5, k6])``;
* ``equidistant`` (fisheye): k1 to k4 on the angle of incidence.

The distortion functions are inverted by fixed-point iteration on normalized coordinates (the
forward model is applied to the current estimate and its error subtracted), which converges for
the distortions of real lenses inside the image.
"""

from __future__ import annotations

import numpy as np

#: camera_info distortion models this module knows
MODELS = ('plumb_bob', 'rational_polynomial', 'equidistant')


class DistortionError(ValueError):
    """A distortion model or coefficient vector that cannot be used."""


def has_distortion(d) -> bool:
    """True when the coefficients distort at all (empty or all zero: a pinhole)."""
    d = np.asarray(d if d is not None else [], dtype=np.float64)
    return d.size > 0 and bool(np.any(d != 0.0))


def distort_normalized(xy: np.ndarray, d, model: str = 'plumb_bob') -> np.ndarray:
    """The forward model: (..., 2) ideal normalized coordinates -> distorted normalized ones."""
    xy = np.asarray(xy, dtype=np.float64)
    x, y = xy[..., 0], xy[..., 1]
    d = np.asarray(d, dtype=np.float64)
    if model == 'equidistant':
        k = np.zeros(4)
        k[:min(4, d.size)] = d[:4]
        r = np.hypot(x, y)
        theta = np.arctan(r)
        t2 = theta * theta
        theta_d = theta * (1 + t2 * (k[0] + t2 * (k[1] + t2 * (k[2] + t2 * k[3]))))
        scale = np.where(r > 1e-12, theta_d / np.maximum(r, 1e-12), 1.0)
        return np.stack([x * scale, y * scale], -1)
    if model not in ('plumb_bob', 'rational_polynomial'):
        raise DistortionError(f'distortion model {model!r} is not supported; use one of {", ".join(MODELS)}')
    c = np.zeros(8)
    c[:min(8, d.size)] = d[:8]
    k1, k2, p1, p2, k3, k4, k5, k6 = c
    r2 = x * x + y * y
    radial = (1 + r2 * (k1 + r2 * (k2 + r2 * k3))) / (1 + r2 * (k4 + r2 * (k5 + r2 * k6)))
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    return np.stack([xd, yd], -1)


def undistort_pixels(uv: np.ndarray, k, d, model: str = 'plumb_bob', iterations: int = 20) -> np.ndarray:
    """(..., 2) distorted pixel coordinates -> the ideal pinhole's pixels under the same K (3x3,
    or camera_info's row-major 9 values). NaN stays NaN; no distortion returns a copy."""
    uv = np.asarray(uv, dtype=np.float64)
    if not has_distortion(d):
        return uv.copy()
    if model not in MODELS:
        raise DistortionError(f'distortion model {model!r} is not supported; use one of {", ".join(MODELS)}')
    K = np.asarray(k, dtype=np.float64).reshape(3, 3)
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    if fx <= 0 or fy <= 0:
        raise DistortionError(f'focal lengths must be positive, got fx {fx}, fy {fy}')
    skew = K[0, 1]
    yn = (uv[..., 1] - cy) / fy
    xn = (uv[..., 0] - cx - skew * yn) / fx
    target = np.stack([xn, yn], -1)
    est = target.copy()
    for _ in range(iterations):
        est = est - (distort_normalized(est, d, model) - target)
    return np.stack([fx * est[..., 0] + skew * est[..., 1] + cx, fy * est[..., 1] + cy], -1)
