"""Synthetic 2D observations of 3D motion: cameras, projection and a detector-error model (ROS-free).

Used by training, benchmarks and the demo. Everything is seeded: the same seed, clip and
configuration give the same observations.

Cameras: pinhole cameras in the ROS optical convention (x right, y down, z forward), placed at
a random azimuth around the person and aimed at the pelvis with extra pitch and roll.

* :class:`UserCameraSampler` (training and evaluation): cameras like users' cameras. Landscape
  and portrait (35 %) frames from 640x480 to 3840x2160, a horizontal field of view of 20 to 90
  degrees, and four kinds of viewpoint (:data:`CAMERA_KINDS`): ``tripod`` (0.8 to 1.8 m high),
  ``handheld`` (1.2 to 1.8 m, pitch and roll up to 10 to 12 degrees), ``elevated`` (2.2 to 4 m,
  a security camera looking down up to 45 degrees) and ``low`` (0.3 to 0.8 m). The distance
  frames the person at 25 to 90 % of the image height (1 to 30 m).
* :class:`CameraSampler` (the earlier, narrow set): 640x480 landscape, 2 to 8 m away, 0.5 to 2 m
  high, a horizontal field of view of 45 to 75 degrees.

Detector errors (:class:`DetectorErrorModel`), per keypoint k with COCO's per-keypoint
spread sigma_k (Ruggero Ronchi & Perona 2017, the OKS constants) and the person's box
size s = sqrt(box width * box height):

* Gaussian noise of standard deviation ``noise * sigma_k * s``;
* confidence that falls with the error: c = clip(1 - e / (4 noise sigma_k s) + N(0, 0.05));
* self-occlusion: a keypoint behind the torso (farther than the torso centre by more than
  ``self_occlusion_depth`` and inside the torso's image box), or the far ear, gets three
  times the noise and confidence U(0.05, 0.35);
* occluders: with probability ``occluder_rate`` per frame a box of 30 to 60 % of the person's
  box appears for 5 to 20 frames; keypoints inside it get confidence U(0, 0.2) and five
  times the noise;
* left/right swaps of one limb pair with probability ``swap_rate`` per frame;
* outliers: with probability ``outlier_rate`` a keypoint lands anywhere in the box (its
  confidence stays as if it were right);
* dropped frames: with probability ``drop_rate`` the detector returns nothing;
* keypoints outside the image get confidence 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .camera import Camera, look_at
from .rotations import rotvec_to_matrix

#: COCO keypoint spreads (OKS sigmas), COCO-17 order.
COCO_SIGMAS = np.array([0.026, 0.025, 0.025, 0.035, 0.035, 0.079, 0.079, 0.072, 0.072,
                        0.062, 0.062, 0.107, 0.107, 0.087, 0.087, 0.089, 0.089])
#: COCO-17 left/right pairs that a detector swaps.
SWAP_PAIRS = ((1, 2), (3, 4), (5, 6), (7, 8), (9, 10), (11, 12), (13, 14), (15, 16))
TORSO = (5, 6, 11, 12)


@dataclass(frozen=True)
class CameraSampler:
    """The earlier, narrow camera set (see the module docstring)."""

    width: int = 640
    height: int = 480
    fov_deg: tuple = (45.0, 75.0)        #: horizontal field of view
    distance: tuple = (2.0, 8.0)         #: horizontal distance to the person (m)
    camera_height: tuple = (0.5, 2.0)    #: above the floor (m)
    pitch_deg: tuple = (-5.0, 5.0)       #: extra pitch on top of aiming at the pelvis
    roll_deg: tuple = (-5.0, 5.0)

    def sample(self, rng: np.random.Generator, pelvis: np.ndarray, heading: float | None = None,
               person_height: float = 1.75) -> Camera:
        """A camera looking at a person whose pelvis is at ``pelvis``; ``heading`` fixes the azimuth
        (``person_height`` is not used: the ranges are fixed)."""
        fov = np.deg2rad(rng.uniform(*self.fov_deg))
        f = 0.5 * self.width / np.tan(0.5 * fov)
        az = rng.uniform(0, 2 * np.pi) if heading is None else heading
        dist = rng.uniform(*self.distance)
        h = rng.uniform(*self.camera_height)
        pos = np.array([pelvis[0] + dist * np.cos(az), pelvis[1] + dist * np.sin(az), h])
        target = np.array([pelvis[0], pelvis[1], pelvis[2]])
        pitch = np.deg2rad(rng.uniform(*self.pitch_deg))
        target[2] += np.tan(pitch) * dist
        rot = look_at(pos, target, np.deg2rad(rng.uniform(*self.roll_deg)))
        return Camera(self.width, self.height, f, f, self.width / 2.0, self.height / 2.0, rot, pos)


#: Viewpoint kinds of :class:`UserCameraSampler`: share of the draws, camera height above the
#: floor (m), extra pitch (degrees, negative looks down) and roll on top of aiming at the pelvis.
CAMERA_KINDS = {
    'tripod': {'weight': 0.35, 'height': (0.8, 1.8), 'pitch': (-5.0, 5.0), 'roll': (-3.0, 3.0)},
    'handheld': {'weight': 0.30, 'height': (1.2, 1.8), 'pitch': (-10.0, 10.0), 'roll': (-12.0, 12.0)},
    'elevated': {'weight': 0.25, 'height': (2.2, 4.0), 'pitch': (-10.0, 5.0), 'roll': (-3.0, 3.0)},
    'low': {'weight': 0.10, 'height': (0.3, 0.8), 'pitch': (-5.0, 10.0), 'roll': (-5.0, 5.0)},
}
#: Frame sizes (landscape; portrait swaps them): VGA, 720p, 1080p, 4K.
RESOLUTIONS = ((640, 480), (1280, 720), (1920, 1080), (3840, 2160))


@dataclass(frozen=True)
class UserCameraSampler:
    """Cameras like users' cameras (see the module docstring); ``kinds`` restricts the viewpoints
    (e.g. ``('elevated',)`` to score one kind)."""

    kinds: tuple = tuple(CAMERA_KINDS)
    resolutions: tuple = RESOLUTIONS
    portrait: float = 0.35               #: share of portrait frames
    fov_deg: tuple = (20.0, 90.0)        #: horizontal field of view (across the image width)
    framing: tuple = (0.25, 0.9)         #: the person's standing height over the image height
    distance: tuple = (1.0, 30.0)        #: limits of the horizontal distance (m)
    max_look_down_deg: float = 45.0      #: steepest view down onto the pelvis

    def __post_init__(self):
        unknown = [k for k in self.kinds if k not in CAMERA_KINDS]
        if unknown or not self.kinds:
            raise ValueError(f'camera kinds must be some of {", ".join(CAMERA_KINDS)}, got {list(self.kinds)}')

    def sample_kind(self, rng: np.random.Generator) -> str:
        w = np.array([CAMERA_KINDS[k]['weight'] for k in self.kinds])
        return self.kinds[int(rng.choice(len(self.kinds), p=w / w.sum()))]

    def sample(self, rng: np.random.Generator, pelvis: np.ndarray, heading: float | None = None,
               person_height: float = 1.75, kind: str | None = None) -> Camera:
        """A camera looking at a person of ``person_height`` whose pelvis is at ``pelvis``."""
        kind = kind or self.sample_kind(rng)
        spec = CAMERA_KINDS[kind]
        width, height = self.resolutions[int(rng.integers(len(self.resolutions)))]
        if rng.random() < self.portrait:
            width, height = height, width
        fov = np.deg2rad(rng.uniform(*self.fov_deg))
        f = 0.5 * width / np.tan(0.5 * fov)
        frac = rng.uniform(*self.framing)
        dist = float(np.clip(person_height * f / (frac * height), *self.distance))
        h = rng.uniform(*spec['height'])
        drop = h - pelvis[2]
        if drop > 0:        # no steeper than max_look_down_deg onto the pelvis
            dist = max(dist, drop / np.tan(np.deg2rad(self.max_look_down_deg)))
        az = rng.uniform(0, 2 * np.pi) if heading is None else heading
        pos = np.array([pelvis[0] + dist * np.cos(az), pelvis[1] + dist * np.sin(az), h])
        target = np.array(pelvis, dtype=np.float64)
        vfov = 2 * np.arctan(0.5 * height / f)
        pitch = np.clip(np.deg2rad(rng.uniform(*spec['pitch'])), -0.25 * vfov, 0.25 * vfov)   # keep the pelvis in view
        target[2] += np.tan(pitch) * dist
        rot = look_at(pos, target, np.deg2rad(rng.uniform(*spec['roll'])))
        return Camera(width, height, f, f, width / 2.0, height / 2.0, rot, pos)


def camera_sampler(name: str):
    """A sampler by name: ``users`` (all kinds), one kind of :data:`CAMERA_KINDS`, or ``classic``
    (:class:`CameraSampler`)."""
    if name == 'classic':
        return CameraSampler()
    if name == 'users':
        return UserCameraSampler()
    if name in CAMERA_KINDS:
        return UserCameraSampler(kinds=(name,))
    raise ValueError(f'unknown cameras {name!r}: users, classic or one of {", ".join(CAMERA_KINDS)}')


#: Names :func:`camera_sampler` knows.
CAMERA_CHOICES = ('users', *CAMERA_KINDS, 'classic')


@dataclass(frozen=True)
class DetectorErrorModel:
    """Parameters of the detector-error model (see the module docstring)."""

    noise: float = 0.5                   #: Gaussian noise scale, times sigma_k times the box size
    outlier_rate: float = 0.01           #: per keypoint
    swap_rate: float = 0.01              #: per frame
    occluder_rate: float = 0.02          #: per frame, chance an occluder appears
    drop_rate: float = 0.01              #: per frame, detector returns nothing
    self_occlusion_depth: float = 0.12   #: metres behind the torso centre


@dataclass
class Observations:
    """Synthetic detections of a clip."""

    keypoints: np.ndarray     #: (F, 17, 3) x, y, confidence; NaN rows for dropped frames
    dropped: np.ndarray       #: (F,) bool, no detection this frame
    truth_2d: np.ndarray      #: (F, 17, 2) exact projections
    camera: Camera


def observe(sites: np.ndarray, camera: Camera, rng: np.random.Generator,
            model: DetectorErrorModel = DetectorErrorModel()) -> Observations:
    """Detections of (F, 17, 3) COCO-17 world positions through ``camera``."""
    sites = np.asarray(sites, dtype=np.float64)
    n = sites.shape[0]
    uv, depth = camera.project(sites)
    out = np.zeros((n, 17, 3))
    dropped = rng.random(n) < model.drop_rate
    occluder = None      # (frames left, box x0 y0 x1 y1 relative to the person's box)
    for f in range(n):
        p = uv[f].copy()
        lo, hi = p.min(axis=0), p.max(axis=0)
        size = float(np.sqrt(max(hi[0] - lo[0], 1.0) * max(hi[1] - lo[1], 1.0)))
        sigma = model.noise * COCO_SIGMAS * size
        scale = np.ones(17)
        conf_cap = np.ones(17)
        # self-occlusion: behind the torso and inside its image box; the far ear
        torso_depth = depth[f, list(TORSO)].mean()
        tlo, thi = p[list(TORSO)].min(axis=0), p[list(TORSO)].max(axis=0)
        behind = (depth[f] > torso_depth + model.self_occlusion_depth) & np.all((p >= tlo) & (p <= thi), axis=1)
        behind[list(TORSO)] = False
        far_ear = 3 if depth[f, 3] > depth[f, 4] else 4
        if abs(depth[f, 3] - depth[f, 4]) > 0.05:
            behind[far_ear] = True
        scale[behind] = 3.0
        conf_cap[behind] = rng.uniform(0.05, 0.35, behind.sum())
        # occluders
        if occluder is None and rng.random() < model.occluder_rate:
            w, h = rng.uniform(0.3, 0.6, 2)
            x0, y0 = rng.uniform(0, 1 - w), rng.uniform(0, 1 - h)
            occluder = [int(rng.integers(5, 21)), (x0, y0, x0 + w, y0 + h)]
        if occluder is not None:
            x0, y0, x1, y1 = occluder[1]
            rel = (p - lo) / np.maximum(hi - lo, 1.0)
            inside = (rel[:, 0] >= x0) & (rel[:, 0] <= x1) & (rel[:, 1] >= y0) & (rel[:, 1] <= y1)
            scale[inside] = 5.0
            conf_cap[inside] = rng.uniform(0.0, 0.2, inside.sum())
            occluder[0] -= 1
            if occluder[0] <= 0:
                occluder = None
        noise = rng.normal(0.0, 1.0, (17, 2)) * (sigma * scale)[:, None]
        det = p + noise
        err = np.linalg.norm(noise, axis=1)
        conf = np.clip(1.0 - err / (4.0 * np.maximum(sigma, 1e-6)) + rng.normal(0, 0.05, 17), 0.05, 1.0)
        conf = np.minimum(conf, conf_cap)
        outliers = rng.random(17) < model.outlier_rate
        det[outliers] = lo + rng.random((outliers.sum(), 2)) * (hi - lo)
        if rng.random() < model.swap_rate:
            a, b = SWAP_PAIRS[int(rng.integers(len(SWAP_PAIRS)))]
            det[[a, b]] = det[[b, a]]
        outside = ((det[:, 0] < 0) | (det[:, 0] >= camera.width) | (det[:, 1] < 0)
                   | (det[:, 1] >= camera.height) | (depth[f] <= 0.1))
        conf[outside] = 0.0
        out[f, :, :2] = det
        out[f, :, 2] = conf
    out[dropped] = np.nan
    return Observations(out, dropped, uv, camera)


# --- the detector's own 3D ---------------------------------------------------------------------
#: Per-keypoint multiplier of the 3D errors: the face and torso are found best, the hands and
#: feet worst (the per-joint spread of single-image 3D pose errors; COCO-17 order).
LANDMARK_GAIN = np.array([0.8, 0.8, 0.8, 0.8, 0.8, 1.0, 1.0, 1.4, 1.4, 1.9, 1.9, 0.7, 0.7, 1.3, 1.3, 1.7, 1.7])
#: Limbs (COCO-17 indices, root first) whose depth a single view can get mirrored.
LANDMARK_LIMBS = ((5, 7, 9), (6, 8, 10), (11, 13, 15), (12, 14, 16))


@dataclass(frozen=True)
class Landmark3DErrorModel:
    """Errors of a detector's metric, hip-centred 3D keypoints in the camera's axes (MediaPipe
    Pose's world landmarks and the like; see :func:`observe_3d`).

    What such a detector gets wrong, and how it is modelled (every process is per frame and
    correlated over ``correlation_s`` seconds, so a window sees mostly a bias, a clip a slowly
    wandering one; standard deviations in metres, times :data:`LANDMARK_GAIN` per keypoint):

    * the body's size: it assumes an average body, so the points are scaled by a log-normal
      factor of spread ``scale_sd``;
    * the body's orientation: a rotation about a random axis of ``rotation_deg`` degrees;
    * per-keypoint bias, larger along the optical axis (``depth``) than across the image
      (``lateral``): depth is what one image tells least;
    * frame-to-frame jitter (``jitter_lateral``, ``jitter_depth``);
    * mirrored limbs: with probability ``flip_rate`` per window-length stretch a limb's depth
      about its root is mirrored (the monocular forward / backward ambiguity);
    * frames without 3D (``drop_rate``) and a visibility-like confidence U(0.5, 1).

    The defaults put the points at a PA-MPJPE of about 100 to 120 mm on the validation clips, the
    range MediaPipe's world landmarks scored against multi-view triangulation on real video
    (101 and 121 mm over two views of one calibrated recording)."""

    scale_sd: float = 0.08
    rotation_deg: float = 8.0
    lateral: float = 0.03
    depth: float = 0.08
    jitter_lateral: float = 0.008
    jitter_depth: float = 0.02
    flip_rate: float = 0.05
    drop_rate: float = 0.05
    correlation_s: float = 1.0


def _correlated(rng: np.random.Generator, n: int, shape: tuple, rho: float) -> np.ndarray:
    """(n, *shape) unit-variance AR(1) noise with lag-one correlation ``rho``."""
    out = np.empty((n,) + shape)
    out[0] = rng.normal(size=shape)
    k = np.sqrt(max(1.0 - rho * rho, 0.0))
    for f in range(1, n):
        out[f] = rho * out[f - 1] + k * rng.normal(size=shape)
    return out


def observe_3d(sites: np.ndarray, camera: Camera, rng: np.random.Generator,
               model: Landmark3DErrorModel = Landmark3DErrorModel(), fps: float = 30.0) -> np.ndarray:
    """A detector's 3D keypoints of (F, 17, 3) COCO-17 world positions seen by ``camera``:
    (F, 17, 4) x, y, z (metres, camera axes, origin midway between the hips) and confidence;
    frames without 3D are NaN. See :class:`Landmark3DErrorModel`."""
    sites = np.asarray(sites, dtype=np.float64)
    n = len(sites)
    cam = camera.to_camera(sites.reshape(-1, 3)).reshape(n, 17, 3)
    rel = cam - 0.5 * (cam[:, 11] + cam[:, 12])[:, None]
    rho = float(np.exp(-1.0 / max(model.correlation_s * fps, 1e-6)))
    gain = LANDMARK_GAIN[None, :, None]
    sd = np.array([model.lateral, model.lateral, model.depth])
    jit = np.array([model.jitter_lateral, model.jitter_lateral, model.jitter_depth])
    out = rel.copy()
    # mirrored limbs: the limb's depth about its root, for stretches of about a window
    for limb in LANDMARK_LIMBS:
        flipped = np.zeros(n, bool)
        f = 0
        while f < n:
            if rng.random() < model.flip_rate:
                flipped[f:f + 16] = True
            f += 16
        if flipped.any():
            root = out[flipped, limb[0], 2][:, None]
            out[np.ix_(flipped, limb[1:], [2])] = (2 * root - out[flipped][:, limb[1:], 2])[..., None]
    out = out + _correlated(rng, n, (17, 3), rho) * sd * gain + rng.normal(size=(n, 17, 3)) * jit * gain
    rot = rotvec_to_matrix(_correlated(rng, n, (3,), rho) * np.radians(model.rotation_deg) / np.sqrt(3))
    out = np.einsum('fij,fkj->fki', rot, out)
    out *= np.exp(_correlated(rng, n, (), rho) * model.scale_sd)[:, None, None]
    out -= 0.5 * (out[:, 11] + out[:, 12])[:, None]
    conf = rng.uniform(0.5, 1.0, (n, 17, 1))
    res = np.concatenate([out, conf], axis=-1)
    res[rng.random(n) < model.drop_rate] = np.nan
    return res
