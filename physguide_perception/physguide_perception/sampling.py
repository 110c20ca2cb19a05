"""Physics-guided few-step sampling and the sliding-window estimator (ROS-free).

:func:`guided_sample` is the paper's Sec. 3.4 on one window: x_T is a sample of the encoder's
Gaussians N(mu, sigma) (Sec. 3.2); T reverse steps follow (:class:`.diffusion.MotionScheduler`,
DDIM from the predicted x_0). In the last ``guided`` of them the tracker follows the current
motion x_t, and the denoiser gets the tracked motion as its input together with the
condition c_t (features, encoder mean, reprojection gradient of the tracked joints, success mask; see
:mod:`.guidance`); the reverse step then starts from the tracked motion (Eq. 11). In the
other steps the gradient and the mask are zeros. ``steps = 0`` returns the encoder sample itself.
With ``SamplerConfig.mirror`` (the default ``'all'``) the encoder and the denoiser also see the
window's mirror image, and their answers are averaged with its reflected ones (:mod:`.mirror`).

The tracker is a callback (:class:`TrackerBackend`): the in-process
:class:`~physguide_physics.tracker.Tracker` (:class:`LocalTracker`) or the ``track_motion``
service of a ``physics_tracker`` node. It simulates the window's uncommitted frames from its
committed state; ``commit`` frames become final.

:class:`SlidingWindowEstimator` streams: frames arrive one by one; once ``lookahead +
stride`` frames are uncommitted (and at least ``min_frames`` of a new track have arrived, or at
the end), it estimates the last ``window`` frames (fewer at the start of a track) and commits all
but the newest ``lookahead``. Every
pushed frame comes out exactly once, as a :class:`FinalFrame` with either a pose or a reason.
With ``EstimatorConfig.fallback`` (the default) the encoder mean's window, put through the same
final steps, is the commit's fallback: each commit is tentative (the tracker commits it only when
every committed frame tracks); where one fails, the mean's window is made then and the commit is
sent again with it, and the tracker commits the mean's where it tracks every committed frame, the
denoised window's otherwise. The mean's window is thus made for the few commits that need it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from physguide_physics.humanoid import Humanoid
from physguide_physics.camera import Camera

from .diffusion import MotionScheduler
from .features import VALID, observation_features
from .fusion import FusionConfig, LandmarkFusion, fit_root_to_keypoints
from .grounding import StanceFeet, ground_frames, ground_to_floor
from .keypoints import MIN_KEYPOINTS
from .guidance import GRAD_DIM, condition, reprojection_gradient
from .mirror import mirror_blend, mirror_condition, mirror_features, mirror_keypoints_3d, mirror_motion
from .motion import SCALE, Kinematics, MotionCodec
from .runtime import MotionModels


#: frame rate of the networks' windows (the training data's; other camera rates are resampled to it)
NETWORK_RATE_HZ = 30.0


#: what ``SamplerConfig.mirror`` averages over the mirror image
MIRROR_MODES = ('none', 'encoder', 'all')


@dataclass(frozen=True)
class SamplerConfig:
    """Reverse diffusion settings (the ablation's knobs)."""

    steps: int = 5            #: T, reverse steps (0: the encoder sample alone)
    guided: int = 1           #: s, physics-guided steps (the last s of the T; 1 measured best, see README)
    gradient: bool = True     #: put the reprojection gradient in the condition (False: tracked motion only)
    sample: bool = True       #: start from a sample of the encoder's Gaussians (False: their mean)
    start: float = 1.0        #: where on the noise schedule the reverse chain starts (1: pure noise of the
                              #: encoder's Gaussians, Eq. 10; below: the encoder's mean noised to that level)
    mirror: str = 'all'       #: also run the networks on the window's mirror image and average the two
                              #: answers (:mod:`.mirror`): 'all' (the encoder's Gaussians and the denoiser's
                              #: predictions; chosen on validation, see the README), 'encoder', 'none'
                              #: (not 'off': YAML reads that as false)

    def validate(self) -> None:
        if self.mirror not in MIRROR_MODES:
            raise ValueError(f"mirror must be one of {', '.join(MIRROR_MODES)}, got {self.mirror!r}")


@dataclass
class TrackOutcome:
    qpos: np.ndarray          #: (N, nq) simulated motion
    success: np.ndarray       #: (N,) bool
    contacts: list = field(default_factory=list)  #: (N,) per-frame contact lists (backend-specific)
    reasons: list = field(default_factory=list)
    fallback: bool = False    #: the frames are the fallback reference's (``simulate(..., fallback=)``)
    committed: bool = True    #: False: a ``tentative`` commit that failed committed nothing


class TrackerBackend(Protocol):
    def simulate(self, qpos: np.ndarray, commit: int, stamps: list, frames: int | None = None,
                 fallback: np.ndarray | None = None, tentative: bool = False) -> TrackOutcome:
        """Simulate (N, nq) world qpos of the frames stamped ``stamps`` from the committed
        state; commit (and publish) the first ``commit``. ``frames``: simulate (and return) only
        the first ``frames`` (the later ones shape the reference's velocities; default all N).
        ``fallback``: (N, nq) committed instead where a committed frame of ``qpos`` fails and it
        tracks them all; ``tentative``: commit nothing unless every committed frame tracks
        (:meth:`physguide_physics.tracker.Tracker.simulate`)."""
    def reset(self) -> None: ...

    # optional: ``simulate_async(...)`` with simulate's arguments returns a :class:`PendingTrack`
    # at once; the estimator then works on while a commit is simulated (see SlidingWindowEstimator)


class PendingTrack(Protocol):
    """A simulation under way: ``done()`` without waiting, ``result()`` waits (and raises what the
    backend raises: TimeoutError, RuntimeError)."""

    def done(self) -> bool: ...
    def result(self) -> TrackOutcome: ...


class LocalTracker:
    """:class:`TrackerBackend` on an in-process tracker."""

    def __init__(self, tracker):
        self.tracker = tracker

    def simulate(self, qpos: np.ndarray, commit: int, stamps: list | None = None,
                 frames: int | None = None, fallback: np.ndarray | None = None,
                 tentative: bool = False) -> TrackOutcome:
        # a simulation that commits nothing (a guided step) needs no contact lists
        res = self.tracker.simulate(qpos, commit=commit, frames=frames, fallback=fallback, tentative=tentative,
                                    contacts=commit > 0)
        return TrackOutcome(res.qpos, res.success, res.contacts, res.reasons, res.fallback, res.committed)

    def reset(self) -> None:
        self.tracker.reset()


@dataclass
class WindowInput:
    """One window of observations: features (H, 56), normalized keypoints (H, 17, 3) and,
    when the detector gives them, its 3D keypoints (H, 17, 4; NaN in frames without)."""

    features: np.ndarray
    keypoints: np.ndarray
    landmarks: np.ndarray | None = None


def _gaussian_weights(n: int, sigma: float) -> np.ndarray:
    t = np.arange(n)
    w = np.exp(-0.5 * ((t[:, None] - t[None, :]) / sigma) ** 2)
    return w / w.sum(axis=1, keepdims=True)


def smooth_motion(qpos: np.ndarray, sigma: float, root_sigma: float | None = None) -> np.ndarray:
    """Gaussian smoothing over time (``sigma`` in frames) of world qpos: hinge angles per
    channel, the root quaternion per component (signs made continuous) and normalised, the root
    position with ``root_sigma`` (default ``sigma``). Windows are short, so the kernel is
    renormalised at the ends. (N, nq)."""
    q = np.array(qpos, dtype=np.float64, copy=True)
    root_sigma = sigma if root_sigma is None else root_sigma
    if len(q) < 2:
        return q
    for k in range(1, len(q)):
        if q[k, 3:7] @ q[k - 1, 3:7] < 0:
            q[k, 3:7] *= -1
    out = q.copy()
    if sigma > 0:
        out[:, 3:] = _gaussian_weights(len(q), sigma) @ q[:, 3:]
        out[:, 3:7] /= np.linalg.norm(out[:, 3:7], axis=1, keepdims=True)
    if root_sigma > 0:
        out[:, :3] = _gaussian_weights(len(q), root_sigma) @ q[:, :3]
    return out


def _encode(models: MotionModels, window: WindowInput, mirror: bool) -> tuple[np.ndarray, np.ndarray]:
    """The encoder's Gaussians (normalized) of the window; with ``mirror`` blended per frame with the
    mirror image's, reflected back (:func:`.mirror.mirror_blend`)."""
    mu, sigma = models.encode(window.features, window.landmarks)
    if not mirror:
        return mu, sigma
    mu_m, sigma_m = models.encode(mirror_features(window.features), mirror_keypoints_3d(window.landmarks))
    mu_back = mirror_motion(models.denormalize(mu_m))
    sigma_back = np.abs(mirror_motion(sigma_m * models.std))      # a signed permutation
    w = mirror_blend(models.denormalize(mu), mu_back, sigma * models.std, sigma_back)[:, None]
    return w * mu + (1 - w) * models.normalize(mu_back), w * sigma + (1 - w) * sigma_back / models.std


def _denoise(models: MotionModels, x_in: np.ndarray, t: int, cond: np.ndarray, mirror: bool,
             cond_mirror: np.ndarray | None = None) -> np.ndarray:
    """The denoiser's x_0 (normalized); with ``mirror`` averaged with its answer on the mirror image
    (``cond_mirror``: the mirror image's condition where the caller has it already)."""
    if not mirror:
        return models.denoise(x_in, t, cond)
    if cond_mirror is None:
        cond_mirror = mirror_condition(cond, models.normalize, models.denormalize)
    flip = lambda xn: models.normalize(mirror_motion(models.denormalize(xn)))  # noqa: E731
    # both in one run of the network (a batch of two: the same answers as two runs, in less time)
    x0, x0_m = models.denoise_batch(np.stack([x_in, flip(x_in)]), t, np.stack([cond, cond_mirror]))
    return 0.5 * (x0 + flip(x0_m))


def guided_sample(models: MotionModels, window: WindowInput, camera: Camera, codec: MotionCodec,
                  kinematics: Kinematics, cfg: SamplerConfig, rng: np.random.Generator,
                  track=None, prior: list | None = None) -> np.ndarray:
    """Denoised motion (H, D), denormalized, of one window.

    ``track(qpos (H, nq)) -> TrackOutcome`` re-simulates the window (needed when
    ``cfg.guided > 0``). ``prior``: a list that gets the encoder's mean (H, D), denormalized.
    """
    if cfg.guided > cfg.steps:
        raise ValueError(f'guided steps ({cfg.guided}) cannot exceed steps ({cfg.steps})')
    mu, sigma = _encode(models, window, cfg.mirror != 'none')
    if prior is not None:
        prior.append(models.denormalize(mu))
    x = mu + sigma * rng.standard_normal(mu.shape) if cfg.sample else mu
    if cfg.steps == 0:
        return models.denormalize(x)
    sched = MotionScheduler(models.scheduler_config)
    sched.set_timesteps(cfg.steps, cfg.start)
    ts = sched.timesteps
    if cfg.start < 1.0:
        # x_t of Eq. 10 with the encoder's mean as the clean motion: the chain refines the estimate
        x = sched.add_noise(mu, x, int(ts[0]))
    plain = condition(window.features, mu)
    # the unguided steps' condition is the same in each: its mirror image once per window
    plain_mirror = mirror_condition(plain, models.normalize, models.denormalize) if cfg.mirror == 'all' else None
    for i, t in enumerate(ts):
        if i >= len(ts) - cfg.guided:
            xd = models.denormalize(x)
            scale = float(np.mean(xd[:, SCALE]))
            out = track(codec.decode(xd, camera))
            x_in = models.normalize(codec.encode(out.qpos, camera, scale=scale))
            if cfg.gradient:
                _, coco = kinematics(out.qpos)
                grad = reprojection_gradient(camera.to_camera(coco), window.keypoints)
            else:
                grad = np.zeros((len(x), GRAD_DIM))
            cond, cond_mirror = condition(window.features, mu, grad, out.success), None
        else:
            x_in, cond, cond_mirror = x, plain, plain_mirror
        x0 = _denoise(models, x_in, int(t), cond, cfg.mirror == 'all', cond_mirror)
        noise = mu + sigma * rng.standard_normal(mu.shape) if models.scheduler_config.eta > 0 else None
        x = sched.step(x0, int(t), x_in, noise).prev_sample
    return models.denormalize(x)


@dataclass(frozen=True)
class EstimatorConfig:
    """Streaming settings."""

    window: int = 16          #: H, frames the networks see
    stride: int = 2           #: new frames between estimates (2 and 2: see the README, Speed)
    lookahead: int = 2        #: newest frames left uncommitted after an estimate (future context)
    physics: bool = True      #: commit through the tracker (False: output the kinematic estimate)
    max_gap: int = 15         #: frames without a usable detection before the person counts as gone
    smooth: float = 2.0       #: Gaussian smoothing (frames) of the final kinematic window before tracking; 0: off
    smooth_root: float | None = 8.0  #: the same for the root position (None: ``smooth``); the depth
                              #: of a single camera jitters most, and the tracker cannot follow a jittering root
    history: bool = True      #: smooth across the window's committed frames (their kinematic poses), not
                              #: only within the new estimate, so that consecutive estimates join
    min_frames: int = 8       #: frames a new track needs before its first estimate (at most window)
    min_keypoints: int = MIN_KEYPOINTS  #: keypoints (of 17) a detection needs to count; fewer (a person mostly out of
                              #: view) is filled in like a missing detection, and the track ends after max_gap
    sampler: SamplerConfig = field(default_factory=SamplerConfig)
    fusion: FusionConfig = field(default_factory=FusionConfig)  #: blending of the detector's 3D keypoints
                              #: into each final window (:mod:`.fusion`; only where frames have them)
    ground: bool = True       #: move each window's kinematic poses (the final ones and those the guidance
                              #: tracks) onto the floor before tracking (:func:`.grounding.ground_to_floor`)
    ground_quantile: float = 0.2  #: the window's floor level: this quantile of its frames' lowest points
    level_feet: float = 1.0   #: turn each final window's standing feet this share of the way toward a level
                              #: sole before tracking (:class:`.grounding.StanceFeet`; 0: off)
    ground_band: float = 0.1  #: then put each final frame whose lowest point is within this height (m) of the
                              #: floor onto it, the frames above it moved as their neighbours
                              #: (:func:`.grounding.ground_frames`; 0: off; 0.1 chosen on validation)
    fallback: bool = True     #: the encoder mean's window as each commit's fallback: where a committed frame of
                              #: the denoised window fails (the tracker declines the tentative commit), the commit
                              #: goes again with the mean's window, committed if it tracks every frame
                              #: (:meth:`~physguide_physics.tracker.Tracker.simulate`; chosen on validation, see the
                              #: README; rows without denoising steps: no effect)
    root_fit: bool = False    #: move each final pose across the floor to where it projects best onto its
                              #: detections (:func:`.fusion.fit_root_to_keypoints`), before smoothing

    def validate(self) -> None:
        if self.stride < 1 or self.lookahead < 0 or self.window < 2:
            raise ValueError('need stride >= 1, lookahead >= 0 and window >= 2')
        if self.stride + self.lookahead > self.window:
            raise ValueError(f'stride + lookahead ({self.stride + self.lookahead}) must not exceed the '
                             f'window ({self.window})')
        if not 1 <= self.min_keypoints <= 17:
            raise ValueError(f'min_keypoints ({self.min_keypoints}) must be within 1..17')
        if not 0 <= self.min_frames <= self.window:
            raise ValueError(f'min_frames ({self.min_frames}) must be within 0..window ({self.window})')
        if not 0.0 <= self.ground_quantile <= 1.0:
            raise ValueError(f'ground_quantile ({self.ground_quantile}) must be within 0..1')
        if not 0.0 <= self.level_feet <= 1.0:
            raise ValueError(f'level_feet ({self.level_feet}) must be within 0..1')
        if not 0.0 <= self.ground_band <= 1.0:
            raise ValueError(f'ground_band ({self.ground_band}) must be within 0..1 m')
        self.sampler.validate()
        self.fusion.validate()


@dataclass
class FinalFrame:
    """The estimator's verdict on one input frame."""

    stamp: object
    qpos: np.ndarray | None   #: (nq,) output pose (simulated when physics is on), None when there is none
    kinematic: np.ndarray | None  #: (nq,) the denoised kinematic pose
    success: bool             #: tracked successfully (always True without physics when a pose exists)
    status: str               #: 'ok', 'tracking_failed', 'no_person', 'interpolated'
    contacts: list = field(default_factory=list)


class SlidingWindowEstimator:
    """Streaming estimation over a sliding window; see the module docstring."""

    def __init__(self, models: MotionModels, humanoid: Humanoid, camera: Camera, cfg: EstimatorConfig,
                 tracker: TrackerBackend | None = None, seed: int = 0):
        cfg.validate()
        if cfg.physics and tracker is None:
            raise ValueError('physics=True needs a tracker backend')
        self.models, self.cfg, self.tracker = models, cfg, tracker
        self.codec = MotionCodec(humanoid)
        self.body_scale = self.codec.scale
        self.kinematics = Kinematics(humanoid)
        self.fusion = LandmarkFusion(self.kinematics, cfg.fusion)
        self.stance_feet = StanceFeet(self.kinematics.model) if cfg.level_feet > 0 else None
        self.camera = camera
        self.seed = seed
        self.rng = np.random.default_rng(seed)
        self.fallbacks = 0                  # frames committed from the encoder mean's window (``cfg.fallback``)
        self._ready: list[FinalFrame] = []  # final frames not yet handed out (a commit resolved meanwhile)
        self._reset_buffers()

    def _reset_buffers(self) -> None:
        self._inflight = None               # the commit being simulated: (PendingTrack, its frames)
        self._stamps: list = []
        self._keypoints: list = []
        self._landmarks: list = []          # the detector's 3D keypoints per frame (17, 4), NaN: none
        self._committed_qpos: list = []     # outputs of committed frames still in the window
        self._committed_kin: list = []      # their kinematic poses
        self._n_committed = 0               # frames of the buffer that are final
        self._gap = 0

    def reset(self) -> None:
        """Forget the track (the tracker's committed state too). A commit under way is waited for
        first; its frames come out of the next push, poll or flush."""
        self._resolve_inflight()
        self._reset_buffers()
        if self.tracker is not None:
            self.tracker.reset()

    def abandon(self) -> list:
        """Drop the frames without a result yet: pending, committed but still being simulated, or
        resolved and not handed out (for example when the tracker cannot be reached); returns their
        stamps so the caller can report them. The tracker's state is left alone."""
        stamps = [fr.stamp for fr in self._ready]
        if self._inflight is not None:
            stamps += self._inflight[1]['stamps']
        stamps += self._stamps[self._n_committed:]
        self._ready = []
        self._reset_buffers()
        return stamps

    def poll(self) -> list[FinalFrame]:
        """The frames of a commit that has been simulated meanwhile (without waiting); [] when
        none. A caller that streams calls it when the backend says a simulation is done."""
        if self._inflight is not None and self._inflight[0].done():
            self._resolve_inflight()
        return self._take_ready()

    def set_camera(self, camera: Camera) -> None:
        self.camera = camera

    @property
    def pending(self) -> int:
        """Frames pushed and not yet final."""
        return len(self._stamps) - self._n_committed

    def push(self, stamp, keypoints: np.ndarray, landmarks: np.ndarray | None = None) -> list[FinalFrame]:
        """Add a frame ((17, 3) pixels and confidence; NaN or all-zero confidence: no detection)
        and optionally the detector's 3D keypoints of it ((17, 4): x, y, z in metres in the camera's
        axes, hip-centred, and confidence; physguide_msgs/Keypoints3D)."""
        kp = np.asarray(keypoints, dtype=np.float64).reshape(17, 3)
        lm = (np.full((17, 4), np.nan) if landmarks is None
              else np.asarray(landmarks, dtype=np.float64).reshape(17, 4))
        feats, _ = observation_features(kp[None], self.camera, self.body_scale,
                                        min_keypoints=self.cfg.min_keypoints)
        usable = bool(feats[0, VALID] > 0)
        out: list[FinalFrame] = self.poll()          # a commit simulated meanwhile comes first
        if not usable:
            self._gap += 1
            if self._gap > self.cfg.max_gap:
                # the person is gone: commit what was seen, report the frames since as
                # no_person (those not already committed), and start afresh
                tail = min(self._gap - 1, self.pending)
                if self.pending - tail > 0:
                    out += self._estimate(commit=self.pending - tail, wait=True)
                gone = self._stamps[len(self._stamps) - tail:] if tail else []
                self._resolve_inflight()
                out += self._take_ready()
                out += [FinalFrame(st, None, None, False, 'no_person') for st in gone]
                self.reset()
                out.append(FinalFrame(stamp, None, None, False, 'no_person'))
                return out
            if self.pending == 0 and not self._stamps:
                out.append(FinalFrame(stamp, None, None, False, 'no_person'))
                return out
        else:
            self._gap = 0
        self._stamps.append(stamp)
        self._keypoints.append(kp)
        self._landmarks.append(lm)
        c = self.cfg
        # the first estimate of a track need not wait for a full window: shorter windows are
        # estimated as they are (the networks run on any length)
        if self.pending >= c.lookahead + c.stride and len(self._stamps) >= c.min_frames:
            out += self._estimate(commit=self.pending - c.lookahead)
        return out

    def flush(self) -> list[FinalFrame]:
        """Commit every pending frame (end of stream, or the person left), waiting for the
        simulation; then start afresh."""
        out = self._estimate(commit=self.pending, wait=True) if self.pending > 0 else []
        self.reset()
        return out + self._take_ready()

    def _take_ready(self) -> list[FinalFrame]:
        out, self._ready = self._ready, []
        return out

    def _resolve_inflight(self) -> None:
        """Wait for the commit under way (if any) and make its final frames (into ``_ready``). A
        backend failure propagates and leaves the commit's frames for :meth:`abandon`."""
        if self._inflight is None:
            return
        pending, rec = self._inflight
        res = self._decided(rec, pending.result())
        self._inflight = None
        self._finish_commit(rec, res)

    def _decided(self, rec: dict, res: TrackOutcome) -> TrackOutcome:
        """A commit's outcome: a tentative commit that committed nothing (a committed frame failed)
        is sent again with its fallback, the encoder mean's window, made now; that call commits."""
        if res.committed:
            return res
        other = rec['make_fallback']()
        commit = len(rec['stamps'])
        rec['fallback'] = other[:commit]
        return self.tracker.simulate(rec['sent'], commit, rec['sent_stamps'], frames=commit, fallback=other)

    def _finish_commit(self, rec: dict, res: TrackOutcome | None) -> None:
        """Final frames of a commit from its simulation (``res``; None: the kinematic poses)."""
        if res is not None and res.fallback:
            # the tracker committed the encoder mean's window: its poses are the frames' kinematic
            # ones, in the history the next windows join too (the same arrays)
            self.fallbacks += len(rec['stamps'])
            for qk, qf in zip(rec['kin'], rec['fallback']):
                qk[...] = qf
        for k, (stamp, qk, detected) in enumerate(zip(rec['stamps'], rec['kin'], rec['detected'])):
            if res is None:
                q, ok, contacts = qk, True, []
            else:
                q, ok, contacts = res.qpos[k], bool(res.success[k]), (res.contacts[k] if res.contacts else [])
            status = 'ok' if ok else 'tracking_failed'
            if ok and not detected:
                status = 'interpolated'
            self._ready.append(FinalFrame(stamp, q, qk, ok, status, contacts))
            self._committed_qpos.append(q)
        self._committed_qpos = self._committed_qpos[-self.cfg.window:]

    def _estimate(self, commit: int, wait: bool = False) -> list[FinalFrame]:
        """Estimate the window, then commit its ``commit`` oldest pending frames. With a backend
        that simulates asynchronously the commit's simulation runs on while the caller goes on
        (``wait``: not), and its frames come out later (of poll, push or flush); returns the final
        frames that are ready now, oldest first."""
        c = self.cfg
        n = len(self._stamps)
        start = max(0, n - c.window)
        kp = np.stack(self._keypoints[start:])
        lm = np.stack(self._landmarks[start:])
        lm = lm if np.isfinite(lm[:, 0, 0]).any() else None
        feats, kp_norm = observation_features(kp, self.camera, self.body_scale, min_keypoints=c.min_keypoints)
        first_open = self._n_committed - start          # window index of the first pending frame

        stamps = self._stamps[self._n_committed:]

        # the camera and the committed frames' kinematic poses the window's final steps read, held
        # here: a declined commit's fallback window is made after the estimator has gone on
        camera = self.camera
        committed_kin = self._committed_kin[len(self._committed_kin) - first_open:] if first_open else []

        def joined(qpos):
            """The window's decoded motion with its committed frames' kinematic poses, smoothed."""
            q = np.array(qpos, dtype=np.float64, copy=True)
            if c.history and first_open:
                q[:first_open] = committed_kin
            return smooth_motion(q, c.smooth, c.smooth_root)

        detected = feats[:, VALID] > 0

        def ground(qpos):
            if not c.ground:
                return qpos
            # the floor level of the window smoothed as its final poses are: an encoder sample's poses
            # jump from frame to frame, and the level of the raw ones is that of the lowest jumps
            _, _, lowest = self.kinematics(smooth_motion(qpos, c.smooth, c.smooth_root), lowest=True)
            return ground_to_floor(qpos, lowest, detected, c.ground_quantile)

        def track(qpos):
            qpos = ground(qpos)
            if self._inflight is not None and self._inflight[1]['sent'] is not None:
                # a tentative commit under way is decided first: its fallback would move the state
                self._resolve_inflight()
            if self._inflight is not None:
                # sent now, simulated after the commit under way (the backend answers in order);
                # the tracked history includes that commit
                pending = self.tracker.simulate_async(qpos[first_open:], 0, stamps)
                self._resolve_inflight()
                res = pending.result()
            else:
                res = self.tracker.simulate(qpos[first_open:], 0, stamps)
            if first_open:
                history = np.array(self._committed_qpos[len(self._committed_qpos) - first_open:])
                return TrackOutcome(np.concatenate([history, res.qpos]),
                                    np.concatenate([np.ones(first_open, bool), res.success]))
            return res
        prior = []
        xd = guided_sample(self.models, WindowInput(feats, kp_norm, lm), self.camera, self.codec, self.kinematics,
                           c.sampler, self.rng, track if c.physics else None, prior=prior)

        def final(xd):
            """The window's open frames, as they are tracked, from its decoded motion."""
            decoded = self.codec.decode(xd, camera)
            if lm is not None:          # the detector's 3D blended into the frames still open
                decoded[first_open:] = self.fusion(decoded[first_open:], lm[first_open:], camera)
            if c.root_fit:
                decoded[first_open:] = fit_root_to_keypoints(decoded[first_open:], kp_norm[first_open:], camera,
                                                             self.kinematics, min_keypoints=c.min_keypoints)
            decoded = ground(decoded)
            kin = joined(decoded)
            if self.stance_feet is not None:       # standing judged over the whole window, history included
                kin = self.stance_feet(kin, NETWORK_RATE_HZ, c.level_feet, slice(first_open, None))
            if c.ground_band > 0:                  # the open frames; the committed ones were put down before
                _, _, lowest = self.kinematics(kin, lowest=True)
                kin[first_open:] = ground_frames(kin, lowest, c.ground_band)[first_open:]
            return kin[first_open:]
        tentative = c.physics and c.fallback and c.sampler.steps > 0
        if tentative:
            self._resolve_inflight()           # the history the fallback's window will join is final
        kin = final(xd)
        rec = {'stamps': list(stamps[:commit]), 'kin': [kin[k] for k in range(commit)],
               'detected': [bool(feats[first_open + k, VALID] > 0) for k in range(commit)],
               'fallback': None, 'sent': None}
        if tentative:       # the fallback's window is made only if the tracker declines the commit
            rec.update(sent=kin, sent_stamps=stamps, make_fallback=lambda: final(prior[0]))
        self._resolve_inflight()            # the commits' frames come out in order
        if not c.physics:
            self._finish_commit(rec, None)
        elif wait or not hasattr(self.tracker, 'simulate_async'):
            # only the committed frames are simulated; the open ones shape their reference's rates
            res = self.tracker.simulate(kin, commit, stamps, frames=commit, tentative=tentative)
            self._finish_commit(rec, self._decided(rec, res))
        else:
            self._inflight = (self.tracker.simulate_async(kin, commit, stamps, frames=commit, tentative=tentative),
                              rec)
            if self._inflight[0].done():
                self._resolve_inflight()
        self._committed_kin += rec['kin']
        self._n_committed += commit
        # keep only what the next window can see
        keep = c.window
        if len(self._stamps) > keep:
            drop = len(self._stamps) - keep
            drop = min(drop, self._n_committed)
            del self._stamps[:drop], self._keypoints[:drop], self._landmarks[:drop]
            self._n_committed -= drop
        self._committed_kin = self._committed_kin[-keep:]
        return self._take_ready()
