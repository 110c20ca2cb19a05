"""The camera's height, pitch and roll from a person's feet on the floor (ROS-free: numpy, scipy).

Most users do not know how high their camera stands or how far it looks down. A person who
stands or walks in view tells it: the feet are on the floor and the hips and shoulders are
above them at heights that the body fixes. For a camera ``h`` metres above the floor, pitched
down by ``pitch`` and rolled by ``roll`` (yaw does not matter: the world turns with the camera),
the ray through the mid-point of the two ankles meets the plane ``z = ankle height`` at one
point; the mid-hip and mid-shoulder then lie straight above it at their standing heights.
:func:`estimate_camera_from_feet` finds the ``h``, ``pitch`` and ``roll`` that put those
points where the detector saw them, over many frames (a robust least squares, so that a
jump, a bend or a bad detection does not pull the fit), from several starts.

One frame fixes the three numbers in principle (perspective: the body's image size gives its
distance, the feet's image row the angle down to them); many frames at several distances make
the fit well conditioned. The floor found is the one under the person's feet: a person on a
box or a stage gets a floor at the top of the box, which is what a tracker that keeps their
feet on the ground needs ("support surface").

Accuracy on synthetic data with known cameras (users' cameras of
:class:`physguide_physics.synth.UserCameraSampler`, validation walks, the detector-error
model) is in the README and is checked by ``test_camera_estimate``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: COCO-17 indices used: ankles, hips, shoulders
_ANKLES, _HIPS, _SHOULDERS = (15, 16), (11, 12), (5, 6)
MIN_CONFIDENCE = 0.3
#: bounds of the search: height (m), pitch and roll (deg)
HEIGHT_RANGE = (0.1, 8.0)
PITCH_RANGE = (-60.0, 85.0)
ROLL_RANGE = (-45.0, 45.0)


@dataclass(frozen=True)
class BodyHeights:
    """Standing heights (m) above the floor of the mid-ankle, mid-hip and mid-shoulder sites."""

    ankle: float
    hip: float
    shoulder: float

    @staticmethod
    def of_humanoid(humanoid) -> 'BodyHeights':
        """The heights of a :class:`~physguide_physics.humanoid.Humanoid` in its rest pose."""
        from .motion import Kinematics
        _, coco = Kinematics(humanoid)(humanoid.rest_qpos()[None])
        z = coco[0, :, 2]
        return BodyHeights(float(z[list(_ANKLES)].mean()), float(z[list(_HIPS)].mean()),
                           float(z[list(_SHOULDERS)].mean()))


@dataclass(frozen=True)
class CameraEstimate:
    """The fit of :func:`estimate_camera_from_feet`."""

    height: float            #: camera height above the person's support surface (m)
    pitch_deg: float         #: down positive
    roll_deg: float          #: clockwise in the image positive
    frames: int              #: frames used (all six keypoints confident)
    residual: float          #: median reprojection residual, in units of the person's image height
    ok: bool                 #: enough frames and a residual a standing person explains
    message: str = ''

    def describe(self) -> str:
        return (f'camera {self.height:.2f} m above the support surface, pitch {self.pitch_deg:.1f} deg down, '
                f'roll {self.roll_deg:.1f} deg ({self.frames} frames, median residual '
                f'{100 * self.residual:.1f} % of the body\'s image height)')


def _rays(uv: np.ndarray, fx: float, fy: float, cx: float, cy: float) -> np.ndarray:
    return np.stack([(uv[..., 0] - cx) / fx, (uv[..., 1] - cy) / fy, np.ones(uv.shape[:-1])], -1)


def _residuals(p, rays_a, obs, scale, heights: BodyHeights, intr, prior=None):
    from .motion import camera_pose_from_parameters
    h, pitch, roll = p
    rot, pos = camera_pose_from_parameters(h, pitch, roll, 0.0)
    fx, fy, cx, cy = intr
    d = rays_a @ rot                                  # camera -> world directions (rows)
    down = d[:, 2]
    ok = down < -1e-3
    t = np.where(ok, (heights.ankle - h) / np.where(ok, down, -1.0), 0.0)
    foot = pos + t[:, None] * d
    out = []
    for k, dz in enumerate((heights.hip - heights.ankle, heights.shoulder - heights.ankle)):
        pw = foot + np.array([0.0, 0.0, dz])
        pc = (pw - pos) @ rot.T
        z = np.maximum(pc[:, 2], 1e-3)
        uv = np.stack([fx * pc[:, 0] / z + cx, fy * pc[:, 1] / z + cy], -1)
        r = (uv - obs[:, k]) / scale[:, None]
        r[~ok] = 10.0                                 # the foot ray misses the floor: a bad camera
        out.append(r)
    r = np.concatenate(out, axis=1).ravel()
    if prior is not None:                     # (height, sigma, roll sigma, frames): the usual camera,
        n = prior[3]                          # as n frames that are 2 % off per sigma
        r = np.concatenate([r, np.full(n, 0.02 * (h - prior[0]) / prior[1]), np.full(n, 0.02 * roll / prior[2])])
    return r


def select_frames(keypoints: np.ndarray, min_confidence: float = MIN_CONFIDENCE) -> np.ndarray:
    """Indices of the frames whose ankles, hips and shoulders are all detected confidently."""
    kp = np.asarray(keypoints, dtype=np.float64)
    idx = list(_ANKLES + _HIPS + _SHOULDERS)
    conf = np.nan_to_num(kp[:, idx, 2], nan=0.0)
    finite = np.isfinite(kp[:, idx, :2]).all(axis=(1, 2))
    return np.flatnonzero(finite & (conf >= min_confidence).all(axis=1))


def _observations(keypoints: np.ndarray, fx: float, fy: float, cx: float, cy: float):
    """What the fit uses: the usable frames' indices, the rays through their mid-ankles, the mid-hip
    and mid-shoulder pixels (N, 2, 2) and the body's image size (px, N)."""
    kp = np.asarray(keypoints, dtype=np.float64).reshape(-1, 17, 3)
    use = select_frames(kp)
    kp = kp[use]
    mid = lambda pair: kp[:, list(pair), :2].mean(axis=1)  # noqa: E731
    ankle, hip, shoulder = mid(_ANKLES), mid(_HIPS), mid(_SHOULDERS)
    scale = np.maximum(np.linalg.norm(shoulder - ankle, axis=1), 1.0)
    return use, _rays(ankle, fx, fy, cx, cy), np.stack([hip, shoulder], axis=1), scale


def estimate_camera_from_feet(keypoints: np.ndarray, fx: float, fy: float, cx: float, cy: float,
                              heights: BodyHeights, min_frames: int = 10,
                              max_residual: float = 0.15, prior_height: float | None = 1.5,
                              prior_sigma: float = 0.5, prior_roll_sigma: float = 3.0) -> CameraEstimate:
    """Camera height, pitch and roll from (N, 17, 3) COCO-17 detections (pixels, confidence) of
    one person standing or walking on a flat floor, seen by a pinhole camera (``fx`` .. ``cy``;
    undistort the keypoints first).

    A person seen at one distance leaves one direction nearly undetermined (a higher camera
    pitched further down sees the same image) and the roll is hard to tell from a small tilt of
    the body, so the fit carries a weak prior: the camera height is about ``prior_height`` (sigma
    ``prior_sigma`` m) and the roll about 0 (sigma ``prior_roll_sigma`` degrees), each weighed like
    the frames; ``prior_height`` None: no prior.
    ``ok`` is False, with the reason in ``message``, when fewer than ``min_frames`` frames have
    the six keypoints or the median residual exceeds ``max_residual`` (a fraction of the person's
    image height)."""
    from scipy.optimize import least_squares
    use, rays_a, obs, scale = _observations(keypoints, fx, fy, cx, cy)
    if len(use) < min_frames:
        return CameraEstimate(float('nan'), float('nan'), float('nan'), int(len(use)), float('nan'), False,
                              f'{len(use)} frames show the ankles, hips and shoulders (need {min_frames})')
    intr = (fx, fy, cx, cy)
    prior = None if prior_height is None else (prior_height, prior_sigma, prior_roll_sigma, len(use))
    lo = [HEIGHT_RANGE[0], PITCH_RANGE[0], ROLL_RANGE[0]]
    hi = [HEIGHT_RANGE[1], PITCH_RANGE[1], ROLL_RANGE[1]]
    best = None
    for h0 in (0.8, 1.6, 3.0):
        for p0 in (-10.0, 10.0, 35.0):
            res = least_squares(_residuals, [h0, p0, 0.0], args=(rays_a, obs, scale, heights, intr, prior),
                                bounds=(lo, hi), loss='soft_l1', f_scale=0.02, x_scale=[1.0, 10.0, 10.0])
            if best is None or res.cost < best.cost:
                best = res
    r = _residuals(best.x, rays_a, obs, scale, heights, intr).reshape(len(use), -1, 2)
    residual = float(np.median(np.linalg.norm(r, axis=-1)))
    h, pitch, roll = (float(v) for v in best.x)
    ok, message = residual <= max_residual, ''
    if not ok:
        message = (f'median residual {100 * residual:.1f} % of the body\'s image height (at most '
                   f'{100 * max_residual:.0f} %): the person does not stand on a flat floor in these frames')
    return CameraEstimate(h, pitch, roll, int(len(use)), residual, ok, message)


def estimate_height_from_feet(keypoints: np.ndarray, fx: float, fy: float, cx: float, cy: float,
                              heights: BodyHeights, pitch_deg: float, roll_deg: float, min_frames: int = 5,
                              max_residual: float = 0.15) -> CameraEstimate:
    """The camera height above the surface a person stands on, the pitch and roll known (a person
    who stepped onto or off a raised surface: the support moved, the camera did not turn)."""
    from scipy.optimize import least_squares
    use, rays, obs, scale = _observations(keypoints, fx, fy, cx, cy)
    if len(use) < min_frames:
        return CameraEstimate(float('nan'), pitch_deg, roll_deg, int(len(use)), float('nan'), False,
                              f'{len(use)} frames show the ankles, hips and shoulders (need {min_frames})')
    fun = lambda p: _residuals([p[0], pitch_deg, roll_deg], rays, obs, scale, heights, (fx, fy, cx, cy))  # noqa: E731
    best = min((least_squares(fun, [h0], bounds=([HEIGHT_RANGE[0]], [HEIGHT_RANGE[1]]), loss='soft_l1',
                              f_scale=0.02) for h0 in (0.8, 2.0, 4.0)), key=lambda r: r.cost)
    residual = float(np.median(np.linalg.norm(fun(best.x).reshape(len(use), -1, 2), axis=-1)))
    ok = residual <= max_residual
    return CameraEstimate(float(best.x[0]), pitch_deg, roll_deg, int(len(use)), residual, ok,
                          '' if ok else f'median residual {100 * residual:.1f} % of the body\'s image height')
