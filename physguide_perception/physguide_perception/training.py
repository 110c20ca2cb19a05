"""Training of the encoder and the denoiser (torch, CPU).

Data: windows of H frames from the built data set (``physguide data build``), split by subject.
Every epoch of the encoder re-draws the observations: a random camera per window
(:class:`~physguide_physics.synth.UserCameraSampler`) and the detector-error model
(:class:`~physguide_physics.synth.DetectorErrorModel`), seeded by the config's seed and the epoch.

Encoder losses (the paper's Eq. 4 to 9): motion (normalized x, on a reparameterised sample
x = mu + sigma n), shape (body scale), joints (pelvis-relative joint positions in the camera
frame, forward kinematics of the window's body), reprojection (COCO sites against the
detections, confidence-weighted, per-keypoint error capped), all three on the mean, and KL to
N(0, I); plus a Gaussian likelihood term on x, so that sigma says how far mu is off (with the
sample loss alone sigma collapses to nothing, and Eq. 10's noise with it), and two terms the
paper's losses lack and a single camera needs: the root position in the camera frame (in the
normalized motion the depth is one channel of 136, and pelvis-relative joints ignore it) and
joint velocities (the estimate jitters without them). Optionally (``w_foot_height``,
``w_foot_vel``; both networks) the feet the truth stands on: their height over the pelvis along
the world's up and their velocity, against the truth's (:func:`foot_losses`): the tracker
stands the character on the floor, and an estimate whose stance feet hover or slide makes it
lift them.

Denoiser (Eq. 13, 14): x_0 loss plus the same joint, root, velocity and reprojection losses on
the prediction.
Unguided samples: every epoch, ``plain_windows`` windows with observations re-drawn, the frozen
encoder's Gaussians on them, x_t noised toward those Gaussians (Eq. 10) at a uniform timestep.
Guided samples are made as inference makes them (a guided step's input is the tracked motion of
the reverse chain at that step, not noised ground truth): after the first ``rollout_after`` of the
epochs, the model as trained so far rolls the reverse chain out on a cache of windows
(``cache_windows``) from samples of the encoder's Gaussians up to the first guided step, the real
tracker (the subject's humanoid, 480 Hz) follows that x_t once, and the condition is taken from
the tracked motion (:mod:`.guidance`). The tracker in the loop is expensive, hence the cache.

Bodies: joint angles are relative to each subject's built humanoid (its rest posture is the
subject's average one, see :mod:`physguide_physics.dataset`), so forward kinematics in the losses
uses the window's own body; the body scale channel is learned from the shape loss.
Training epochs after the rollout mix these guided samples (the gradient zeroed in a share
``drop_gradient`` of them, so the model also knows guidance by the tracked motion alone) with
as many unguided ones (condition without physics: zeros), and as many states of the model's own
unguided reverse chain, re-rolled every epoch (:func:`chain_samples`). The guided cache is rolled
out twice, after the first third of the epochs and half way through the rest. The condition
always carries the encoder's mean (:mod:`.guidance`).

Outputs in ``out``: ``<name>.pt`` (state dict and config), ``<name>.json`` (configs,
normalization, training summary), ``<name>_log.csv`` (per epoch), ``<name>_loss.png``.
"""

from __future__ import annotations

import csv
import json
import math
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np
import torch

from physguide_physics.humanoid import BodyDims, build_humanoid, mirror_qpos
from physguide_physics.skeleton import FEET
from physguide_physics.synth import DetectorErrorModel, Landmark3DErrorModel, UserCameraSampler, observe, observe_3d
from physguide_physics.tracker import Tracker, TrackerConfig

from .diffusion import MotionScheduler, SchedulerConfig
from .features import FEATURE_DIM, landmark_features, observation_features
from .guidance import CONDITION_DIM, GRAD_DIM, GRADIENT, PRIOR, condition, reprojection_gradient
from .models import Denoiser, DenoiserConfig, Encoder, EncoderConfig, widen_encoder_input
from .motion import LOCAL_ROT, REFERENCE_HEIGHT, ROOT_ROT, SCALE, Kinematics, MotionCodec, body_tree


class TrainingError(RuntimeError):
    """Training cannot run (missing data set, empty split, bad checkpoint)."""


@dataclass(frozen=True)
class EncoderTrainConfig:
    """Training of the encoder."""

    window: int = 16                 #: frames per window (H)
    window_stride: int = 8           #: start of one training window every this many frames
    epochs: int = 40
    windows_per_epoch: int = 2048    #: training windows drawn per epoch (0: all of them)
    val_windows: int = 1024          #: validation windows (whole validation subjects), 0: all
    batch: int = 16
    lr: float = 1e-3
    weight_decay: float = 1e-5
    w_motion: float = 1.0            #: Eq. 5, normalized x
    w_shape: float = 100.0           #: Eq. 6, body scale
    w_joint: float = 400.0           #: Eq. 7, pelvis-relative, m^2 (1 / (5 cm)^2)
    w_root: float = 100.0            #: root position in the camera frame, m^2 (1 / (10 cm)^2)
    w_vel: float = 1000.0            #: joint velocities, (m / frame)^2 (1 / (3 cm)^2)
    w_reproj: float = 1000.0         #: Eq. 8, normalized image coordinates squared
    w_kl: float = 1e-3               #: Eq. 9
    w_foot_height: float = 0.0       #: feet on the floor: height (along the world's up) of the ankle and toe
                                     #: sites over the pelvis in the truth's stance frames, m^2
    w_foot_vel: float = 0.0          #: ... and their velocity there, (m / frame)^2 (see kinematic_losses)
    w_nll: float = 0.1               #: Gaussian likelihood of x under N(mu, sigma): keeps sigma calibrated
    reproj_cap: float = 0.1          #: per-keypoint reprojection error cap (normalized coordinates)
    seed: int = 0
    max_clips: int = 0               #: use at most this many training clips (0: all; smoke runs)
    camera: UserCameraSampler = field(default_factory=UserCameraSampler)
    detector: DetectorErrorModel = field(default_factory=DetectorErrorModel)
    landmarks: Landmark3DErrorModel = field(default_factory=Landmark3DErrorModel)
    landmark_rate: float = 0.5       #: share of windows that come with the detector's 3D keypoints
    init: str = ''                   #: start from this encoder checkpoint (its normalization too;
                                     #: an input without 3D keypoints is widened, see widen_encoder_input)
    mirror: bool = False             #: also train on every clip's mirror twin (WindowData's mirror;
                                     #: tried on validation, not kept: README, Evaluation)


@dataclass(frozen=True)
class DenoiserTrainConfig:
    """Training of the denoiser."""

    window: int = 16
    window_stride: int = 4
    cache_windows: int = 6000        #: windows rolled out and tracked once for the guided samples
    plain_windows: int = 2048        #: unguided windows per epoch, observations re-drawn every epoch
                                     #: (and as many guided ones from the cache, once it exists)
    rollout_after: float = 0.33      #: share of the epochs trained unguided before the rollout
    rollout_steps: int = 5           #: T of the rolled-out schedule (the estimator's default)
    rollout_guided: tuple = (1, 1, 1, 2, 3)  #: s drawn from these per window (1 is the default)
    epochs: int = 40
    batch: int = 64
    lr: float = 1e-3
    weight_decay: float = 1e-5
    drop_gradient: float = 0.2       #: share of guided samples whose gradient is zeroed
    w_joint: float = 400.0
    w_root: float = 100.0
    w_vel: float = 1000.0
    w_reproj: float = 1000.0
    w_foot_height: float = 0.0       #: as EncoderTrainConfig's
    w_foot_vel: float = 0.0
    reproj_cap: float = 0.1
    seed: int = 1
    max_clips: int = 0
    val_windows: int = 512           #: validation windows (whole validation subjects)
    workers: int = 2                 #: processes tracking the cache
    camera: UserCameraSampler = field(default_factory=UserCameraSampler)
    detector: DetectorErrorModel = field(default_factory=DetectorErrorModel)
    landmarks: Landmark3DErrorModel = field(default_factory=Landmark3DErrorModel)
    landmark_rate: float = 0.5       #: share of windows whose encoder input has the detector's 3D keypoints
    #: the rollouts' tracker: the node's, but without the ankle strategy (the shipped denoiser's rollouts
    #: were tracked so, before the strategy became the tracker's default; `make train` reproduces them)
    tracker: TrackerConfig = field(default_factory=lambda: TrackerConfig(stance_foot=0.0))
    scheduler: SchedulerConfig = field(default_factory=SchedulerConfig)
    mirror: bool = False             #: as EncoderTrainConfig's


def _jsonable(obj):
    if hasattr(obj, '__dataclass_fields__'):
        return {k: _jsonable(v) for k, v in asdict(obj).items()}
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    return obj


# --- data --------------------------------------------------------------------------------------
class WindowData:
    """Windows of built clips and their synthetic observations."""

    def __init__(self, data_dir: str | Path, splits=('train',), window: int = 16, stride: int = 8,
                 max_clips: int = 0, mirror: bool = False):
        """With ``mirror`` every clip also comes as its mirror twin (``<clip>:mirror``: the motion
        reflected left to right on the same body, :func:`physguide_physics.humanoid.mirror_qpos`,
        its contact labels traded), twice the windows."""
        import mujoco
        from physguide_physics.dataset import load_clip
        root = Path(data_dir)
        index_path = root / 'index.json'
        if not index_path.is_file():
            raise TrainingError(f'{index_path} not found: run `physguide data build --out {root}` first')
        index = json.loads(index_path.read_text())
        entries = [c for c in index['clips'] if c['split'] in splits and c['frames'] >= window]
        if max_clips:
            entries = entries[:max_clips]
        if not entries:
            raise TrainingError(f'no clips of split {"/".join(splits)} with at least {window} frames in {root}')
        self.window = window
        self.codec = MotionCodec(build_humanoid(BodyDims.standard(REFERENCE_HEIGHT)))
        self.clips = []
        for e in entries:
            clip = load_clip(root / 'clips' / f'{e["clip"]}.npz')
            model = mujoco.MjModel.from_xml_path(str(root / 'bodies' / f'{clip["body"]}.xml'))
            kinematics = Kinematics(model)
            joints, coco = kinematics(clip['qpos'].astype(np.float64))
            height = float(index['bodies'][clip['body']]['height_m'])
            tree = body_tree(model)
            entry = {'id': e['clip'], 'qpos': clip['qpos'].astype(np.float64), 'joints': joints,
                     'coco': coco, 'contacts': clip['contacts'], 'height': height,
                     'body': str(root / 'bodies' / f'{clip["body"]}.json'),
                     'offsets': np.concatenate([tree['offsets'], tree['joint_offset'], tree['coco_offset']])}
            self.clips.append(entry)
            if mirror:
                twin = mirror_qpos(model, entry['qpos'])
                joints, coco = kinematics(twin)
                self.clips.append({**entry, 'id': f'{e["clip"]}:mirror', 'qpos': twin, 'joints': joints,
                                   'coco': coco, 'contacts': np.ascontiguousarray(entry['contacts'][:, ::-1])})
        self.windows = [(i, s) for i, c in enumerate(self.clips)
                        for s in range(0, len(c['qpos']) - window + 1, stride)]

    @property
    def frames(self) -> int:
        return sum(len(c['qpos']) for c in self.clips)

    def draw(self, rng: np.random.Generator, cameras: UserCameraSampler, detector: DetectorErrorModel,
             windows=None, landmarks: Landmark3DErrorModel | None = None, landmark_rate: float = 0.0) -> dict:
        """Observations of ``windows`` (default all): arrays stacked over windows. A share
        ``landmark_rate`` of the windows also gets the detector's 3D keypoints (``landmarks``, the
        features of :func:`.features.landmark_features`; zeros in the others)."""
        out = {k: [] for k in ('features', 'landmarks', 'keypoints', 'x', 'joints', 'qpos', 'height', 'offsets', 'camera',
                               'window', 'body', 'contacts', 'up')}
        for i, s in (self.windows if windows is None else windows):
            c = self.clips[i]
            sl = slice(s, s + self.window)
            cam = cameras.sample(rng, c['qpos'][s, :3], person_height=c['height'])
            obs = observe(c['coco'][sl], cam, rng, detector)
            feats, kp = observation_features(obs.keypoints, cam, c['height'] / REFERENCE_HEIGHT)
            lm = (observe_3d(c['coco'][sl], cam, rng, landmarks)
                  if landmarks is not None and rng.random() < landmark_rate else None)
            out['features'].append(feats)
            out['landmarks'].append(landmark_features(lm, len(feats)))
            out['keypoints'].append(kp)
            out['x'].append(self.codec.encode(c['qpos'][sl], cam, scale=c['height'] / REFERENCE_HEIGHT))
            out['joints'].append(cam.to_camera(c['joints'][sl]))
            out['qpos'].append(c['qpos'][sl])
            out['height'].append(c['height'])
            out['offsets'].append(c['offsets'])
            out['contacts'].append(c['contacts'][sl])
            out['up'].append(cam.rotation[:, 2])       # the world's up in the camera's frame
            out['body'].append(c['body'])
            out['camera'].append(cam)
            out['window'].append((i, s))
        return {k: (np.asarray(v) if k not in ('camera', 'window', 'body') else v) for k, v in out.items()}


def _spread(windows: list, n: int) -> list:
    """At most ``n`` of ``windows`` (0: all), evenly spread over them (so over clips and subjects)."""
    if not n or len(windows) <= n:
        return list(windows)
    return [windows[i] for i in np.linspace(0, len(windows) - 1, n).round().astype(int)]


def _epoch_windows(data: 'WindowData', n: int, rng: np.random.Generator) -> list | None:
    """``n`` training windows drawn for one epoch (all of them when ``n`` is 0 or not smaller)."""
    if not n or len(data.windows) <= n:
        return None
    return [data.windows[i] for i in rng.choice(len(data.windows), size=n, replace=False)]


def normalization(x: np.ndarray, min_std: float = 0.02) -> tuple[np.ndarray, np.ndarray]:
    """Per-channel mean and standard deviation (floored) of (..., D) motion."""
    flat = x.reshape(-1, x.shape[-1])
    return flat.mean(axis=0), np.maximum(flat.std(axis=0), min_std)


# --- differentiable kinematics -------------------------------------------------------------------
def _sixd(d6: torch.Tensor) -> torch.Tensor:
    a, b = d6[..., :3], d6[..., 3:]
    x = a / a.norm(dim=-1, keepdim=True).clamp_min(1e-6)
    b = b - (x * b).sum(-1, keepdim=True) * x
    y = b / b.norm(dim=-1, keepdim=True).clamp_min(1e-6)
    return torch.stack([x, y, torch.cross(x, y, dim=-1)], dim=-1)


class TorchKinematics:
    """Joints and COCO sites (camera frame) of denormalized motion x on given bodies.

    Bodies come per window as one (63, 3) offset table: 22 body origins in the parent frame,
    24 joint sites and 17 COCO sites in their bodies' frames (see :func:`WindowData.draw`).
    """

    def __init__(self, mean: np.ndarray, std: np.ndarray):
        tree = body_tree(build_humanoid(BodyDims.standard(REFERENCE_HEIGHT)).model())
        f = torch.float32
        self.parents = [int(p) for p in tree['parents']]
        self.nb = len(self.parents)
        self.jb, self.cb = torch.tensor(tree['joint_body']), torch.tensor(tree['coco_body'])
        self.mean, self.std = torch.tensor(mean, dtype=f), torch.tensor(std, dtype=f)

    def denorm(self, xn: torch.Tensor) -> torch.Tensor:
        return xn * self.std + self.mean

    def __call__(self, x: torch.Tensor, offsets: torch.Tensor):
        """x (B, H, D) denormalized, offsets (B, 63, 3) -> joints (B, H, 24, 3), coco (B, H, 17, 3)."""
        z = torch.exp(x[..., 2].clamp(-3.0, 5.0))
        root = torch.stack([x[..., 0] * z, x[..., 1] * z, z], dim=-1)
        r0 = _sixd(x[..., ROOT_ROT])
        local = _sixd(x[..., LOCAL_ROT].reshape(*x.shape[:-1], -1, 6))
        off = offsets[:, None]                                             # (B, 1, 63, 3)
        body_off, joint_off, coco_off = off[..., :self.nb, :], off[..., self.nb:self.nb + 24, :], off[..., self.nb + 24:, :]
        rots, pos = [r0], [root]
        for b in range(1, self.nb):
            p = self.parents[b]
            pos.append(pos[p] + (rots[p] @ body_off[..., b, :, None]).squeeze(-1))
            rots.append(rots[p] @ local[..., b - 1, :, :])
        rots, pos = torch.stack(rots, dim=-3), torch.stack(pos, dim=-2)

        def sites(body, o):
            return pos[..., body, :] + (rots[..., body, :, :] @ o[..., None]).squeeze(-1)
        return sites(self.jb, joint_off), sites(self.cb, coco_off)


def kinematic_losses(x_pred_n, batch, fk: TorchKinematics, cfg) -> dict:
    """Losses on the joints of normalized predictions (B, H, D): pelvis-relative joints, the
    root position in the camera frame, joint velocities, and the reprojection of COCO sites."""
    joints, coco = fk(fk.denorm(x_pred_n), batch['offsets'])
    gt = batch['joints']
    rel = (joints - joints[..., :1, :]) - (gt - gt[..., :1, :])
    l_joint = (rel ** 2).sum(-1).mean()
    l_root = ((joints[..., 0, :] - gt[..., 0, :]) ** 2).sum(-1).mean()
    l_vel = (((joints[:, 1:] - joints[:, :-1]) - (gt[:, 1:] - gt[:, :-1])) ** 2).sum(-1).mean()
    w_joint, w_reproj, cap = cfg.w_joint, cfg.w_reproj, cfg.reproj_cap
    z = coco[..., 2].clamp_min(0.1)
    uv = torch.stack([coco[..., 0] / z, coco[..., 1] / z], -1)
    kp = batch['keypoints']
    err = ((uv - kp[..., :2]) ** 2).sum(-1).clamp(max=cap ** 2)
    w = kp[..., 2]
    l_reproj = (w * err).sum() / w.sum().clamp_min(1.0)
    mpjpe = rel.norm(dim=-1).mean()
    out = {'joint': w_joint * l_joint, 'root': cfg.w_root * l_root, 'vel': cfg.w_vel * l_vel,
           'reproj': w_reproj * l_reproj, 'mpjpe_mm': 1000.0 * mpjpe,
           'root_mm': 1000.0 * (joints[..., 0, :] - gt[..., 0, :]).norm(dim=-1).mean()}
    if cfg.w_foot_height > 0 or cfg.w_foot_vel > 0:
        out.update(foot_losses(joints, gt, batch['contacts'], batch['up'], cfg))
    return out


def foot_losses(joints, gt, contacts, up, cfg) -> dict:
    """The feet in the truth's stance (ankle and toe sites of a foot whose contact label is on):
    their height over the pelvis along the world's up (the tracker stands the character on the
    floor, so a stance foot the estimate holds up, or lets sink, is a foot the character lifts or a
    step it misses) and their velocity (a stance foot slides in the estimate, not in the
    simulation), against the truth's. joints, gt (B, H, 24, 3) camera frame; contacts (B, H, 2)
    left, right; up (B, 3) the world's up in the camera frame. Both zero without stance frames."""
    c = contacts[..., [0, 1, 0, 1]]                                    # (B, H, 4): FEET's order
    pred, true = joints[..., FEET, :], gt[..., FEET, :]
    u = up[:, None, None, :]
    dh = ((pred - joints[..., :1, :]) * u).sum(-1) - ((true - gt[..., :1, :]) * u).sum(-1)
    l_h = (c * dh ** 2).sum() / c.sum().clamp_min(1.0)
    cv = c[:, 1:] * c[:, :-1]
    dv = ((pred[:, 1:] - pred[:, :-1]) - (true[:, 1:] - true[:, :-1])) ** 2
    l_v = (cv * dv.sum(-1)).sum() / cv.sum().clamp_min(1.0)
    return {'foot_height': cfg.w_foot_height * l_h, 'foot_vel': cfg.w_foot_vel * l_v,
            'stance_mm': 1000.0 * ((c * dh.abs()).sum() / c.sum().clamp_min(1.0))}


def kinematic_total(kin: dict):
    """The sum of the weighted terms of :func:`kinematic_losses` that training minimizes (the foot
    terms when present; the millimetre figures are not part of it)."""
    return sum(kin[k] for k in ('joint', 'root', 'vel', 'reproj', 'foot_height', 'foot_vel') if k in kin)


def _tensors(d: dict, mean: np.ndarray, std: np.ndarray, idx=None) -> dict:
    sel = (lambda a: a) if idx is None else (lambda a: a[idx])
    f = torch.float32
    return {'features': torch.tensor(sel(d['features']), dtype=f),
            'landmarks': torch.tensor(sel(d['landmarks']), dtype=f),
            'x': torch.tensor((sel(d['x']) - mean) / std, dtype=f),
            'joints': torch.tensor(sel(d['joints']), dtype=f),
            'keypoints': torch.tensor(sel(d['keypoints']), dtype=f),
            'offsets': torch.tensor(sel(d['offsets']), dtype=f),
            'contacts': torch.tensor(sel(d['contacts']), dtype=f),
            'up': torch.tensor(sel(d['up']), dtype=f)}


def _plot(log: list[dict], keys: list[str], path: Path, title: str) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(7, 4))
    ep = [r['epoch'] for r in log]
    for k in keys:
        ax.plot(ep, [r[k] for r in log], label=k)
    ax.set_yscale('log')
    ax.set_xlabel('epoch')
    ax.set_title(title)
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _write_log(log: list[dict], path: Path) -> None:
    """The epochs so far as CSV (rewritten after every epoch; the columns of every row seen)."""
    fields = list(dict.fromkeys(k for row in log for k in row))
    with path.open('w', newline='') as fh:
        w = csv.DictWriter(fh, fieldnames=fields)
        w.writeheader()
        w.writerows(log)


# --- encoder -----------------------------------------------------------------------------------
def train_encoder(data_dir: str | Path, out_dir: str | Path, cfg: EncoderTrainConfig = EncoderTrainConfig(),
                  model_cfg: EncoderConfig = EncoderConfig(), progress: bool = True) -> dict:
    """Train the encoder; returns the summary also written to ``<out>/encoder.json``."""
    from tqdm import tqdm
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    t0 = time.time()
    train = WindowData(data_dir, ('train',), cfg.window, cfg.window_stride, cfg.max_clips, cfg.mirror)
    try:
        val = WindowData(data_dir, ('val',), cfg.window, cfg.window * 2, cfg.max_clips)
        val_windows = _spread(val.windows, cfg.val_windows)
    except TrainingError:          # a data set without validation subjects: every 10th training window
        val, val_windows = train, train.windows[::10]
    lm = (cfg.landmarks, cfg.landmark_rate) if model_cfg.landmark_dim else (None, 0.0)
    first = train.draw(rng, cfg.camera, cfg.detector, _epoch_windows(train, cfg.windows_per_epoch, rng), *lm)
    model = Encoder(model_cfg)
    if cfg.init:
        start, start_summary = load_encoder(cfg.init)
        model.load_state_dict(widen_encoder_input(start.state_dict(), start.config, model_cfg))
        mean, std = np.asarray(start_summary['mean']), np.asarray(start_summary['std'])
    else:
        mean, std = normalization(first['x'])
    fk = TorchKinematics(mean, std)
    val_t = _tensors(val.draw(np.random.default_rng(12345), cfg.camera, cfg.detector, val_windows, *lm), mean, std)
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=cfg.epochs)
    log, best = [], (math.inf, None)
    model.eval()
    with torch.no_grad():                   # the starting point's validation losses (untrained, or --init's)
        initial = {f'val_{k}': float(v) for k, v in encoder_losses(model, val_t, fk, cfg, sample=False).items()}
    bar = tqdm(range(cfg.epochs), desc='train encoder', unit='epoch', disable=not progress)
    for epoch in bar:
        drawn = first if epoch == 0 else train.draw(rng, cfg.camera, cfg.detector,
                                                    _epoch_windows(train, cfg.windows_per_epoch, rng), *lm)
        data = _tensors(drawn, mean, std)
        n = len(data['x'])
        perm = torch.randperm(n)
        model.train()
        sums = {}
        for b in range(0, n, cfg.batch):
            idx = perm[b:b + cfg.batch]
            batch = {k: v[idx] for k, v in data.items()}
            losses = encoder_losses(model, batch, fk, cfg)
            opt.zero_grad()
            losses['total'].backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), 5.0)
            opt.step()
            for k, v in losses.items():
                sums[k] = sums.get(k, 0.0) + float(v.detach()) * len(idx)
        sched.step()
        row = {'epoch': epoch + 1, **{f'train_{k}': v / n for k, v in sums.items()}}
        model.eval()
        with torch.no_grad():
            vl = encoder_losses(model, val_t, fk, cfg, sample=False)
        row.update({f'val_{k}': float(v) for k, v in vl.items()})
        row['seconds'] = round(time.time() - t0, 1)
        log.append(row)
        _write_log(log, out / 'encoder_log.csv')        # as it goes: a long training can be followed
        bar.set_postfix(loss=f'{row["train_total"]:.3f}', val_mpjpe=f'{row["val_mpjpe_mm"]:.1f}mm')
        if row['val_total'] < best[0]:
            best = (row['val_total'], {k: v.clone() for k, v in model.state_dict().items()})
    model.load_state_dict(best[1])
    summary = {'model': _jsonable(model_cfg), 'train': _jsonable(cfg), 'mean': mean.tolist(), 'std': std.tolist(),
               'train_clips': len(train.clips), 'train_frames': train.frames, 'train_windows': len(train.windows),
               'val_clips': len(val.clips), 'seconds': round(time.time() - t0, 1),
               'best_val_total': best[0], 'initial': initial, 'first': log[0], 'final': log[-1]}
    torch.save({'state_dict': model.state_dict(), 'config': _jsonable(model_cfg)}, out / 'encoder.pt')
    (out / 'encoder.json').write_text(json.dumps(summary, indent=1))
    _write_log(log, out / 'encoder_log.csv')
    _plot(log, ['train_total', 'val_total', 'train_motion', 'train_joint', 'train_root', 'train_vel', 'train_reproj'],
          out / 'encoder_loss.png', 'encoder losses')
    return summary


def encoder_losses(model: Encoder, batch: dict, fk: TorchKinematics, cfg: EncoderTrainConfig,
                   sample: bool = True) -> dict:
    mean, log_std = model(batch['features'], batch['landmarks'])
    std = log_std.exp()
    x = mean + std * torch.randn_like(std) if sample else mean
    l_motion = ((x - batch['x']) ** 2).mean()
    l_nll = (0.5 * ((batch['x'] - mean) / std) ** 2 + log_std).mean()
    scale_gt = fk.denorm(batch['x'])[..., SCALE]
    l_shape = ((fk.denorm(mean)[..., SCALE] - scale_gt) ** 2).mean()
    kin = kinematic_losses(mean, batch, fk, cfg)
    l_kl = 0.5 * (mean ** 2 + std ** 2 - 1.0 - 2.0 * log_std).mean()
    total = (cfg.w_motion * l_motion + cfg.w_nll * l_nll + cfg.w_shape * l_shape + kinematic_total(kin)
             + cfg.w_kl * l_kl)
    return {'total': total, 'motion': l_motion, 'nll': l_nll, 'shape': l_shape, 'kl': l_kl, **kin}


def load_encoder(path: str | Path) -> tuple[Encoder, dict]:
    """A trained encoder and its summary (configs, normalization)."""
    path = Path(path)
    if not path.is_file():
        raise TrainingError(f'{path} not found: run `physguide train encoder` first')
    ckpt = torch.load(path, map_location='cpu', weights_only=True)
    config = {'landmark_dim': 0} | dict(ckpt['config'])      # encoders from before the 3D input had none
    model = Encoder(EncoderConfig(**config))
    model.load_state_dict(ckpt['state_dict'])
    model.eval()
    return model, json.loads(path.with_suffix('.json').read_text())


# --- denoiser: tracked cache ----------------------------------------------------------------------
_TRACKERS: dict = {}


def subject_humanoid(body_json: str | Path):
    """The humanoid of a built body (``bodies/<body>.json`` of the data set)."""
    from physguide_physics.body import body_from_json
    return build_humanoid(body_from_json(body_json))


def _track_window(args):
    """Worker: track one window of world qpos with a subject's humanoid."""
    qpos, body, tracker_cfg = args
    key = (body, tracker_cfg)
    if key not in _TRACKERS:
        hum = subject_humanoid(body)
        _TRACKERS[key] = (Tracker(hum, tracker_cfg), Kinematics(hum))
    tracker, kin = _TRACKERS[key]
    tracker.reset()
    res = tracker.simulate(qpos, commit=0)
    _, coco = kin(res.qpos)
    return res.qpos, res.success, coco


def encode_windows(encoder: Encoder, summary: dict, drawn: dict) -> dict:
    """Training tensors of drawn windows with the frozen encoder's Gaussians (mu, sigma) over
    normalized x."""
    mean, std = np.asarray(summary['mean']), np.asarray(summary['std'])
    with torch.no_grad():
        mu, log_std = encoder(torch.tensor(drawn['features'], dtype=torch.float32),
                              torch.tensor(drawn['landmarks'], dtype=torch.float32))
    out = _tensors(drawn, mean, std)
    out['mu'], out['sigma'] = mu, log_std.exp()
    return out


def _landmark_draw(encoder: Encoder, cfg: DenoiserTrainConfig) -> tuple:
    """The 3D-keypoint arguments of :meth:`WindowData.draw` for an encoder (none when it takes none)."""
    return (cfg.landmarks, cfg.landmark_rate) if encoder.config.landmark_dim else (None, 0.0)


def _plain(batch: dict) -> dict:
    """Unguided samples of encoded windows: the condition carries the features, the encoder mean
    and zeros."""
    b, h = batch['x'].shape[:2]
    cond = torch.zeros(b, h, CONDITION_DIM)
    cond[..., :FEATURE_DIM] = batch['features']
    cond[..., PRIOR] = batch['mu']
    return {**batch, 'condition': cond, 'guided': torch.zeros(b, dtype=torch.bool),
            'given': torch.zeros(b, dtype=torch.bool), 'x_in': torch.zeros_like(batch['x']), 't': torch.zeros(b)}


def _inference_timesteps(cfg: DenoiserTrainConfig) -> tuple[MotionScheduler, list]:
    """The scheduler and the timesteps of the T = ``rollout_steps`` schedule inference runs."""
    sched = MotionScheduler(cfg.scheduler)
    sched.set_timesteps(cfg.rollout_steps)
    return sched, [int(t) for t in sched.timesteps]


def _chain(model: Denoiser, x: torch.Tensor, cond: torch.Tensor, sched: MotionScheduler, ts: list,
           stop: np.ndarray) -> list:
    """Deterministic reverse steps (as at inference) from x_T; window b stops before step
    ``stop[b]``. Returns x at every step index (entry i: the input of step i; rows of windows
    that stopped earlier hold their last state)."""
    states = [x.clone()]
    with torch.no_grad():
        for i, t in enumerate(ts[:-1]):
            go = torch.as_tensor(stop > i)
            if go.any():
                x = x.clone()
                x0 = model(x[go], torch.full((int(go.sum()),), float(t)), cond[go])
                x[go] = sched.step(x0, t, x[go]).prev_sample
            states.append(x.clone())
    return states


def chain_samples(model: Denoiser, batch: dict, cfg: DenoiserTrainConfig, gen: torch.Generator) -> dict:
    """Unguided samples on the model's own reverse chain: from x_T a sample of the encoder's
    Gaussians, the deterministic steps of the T = ``rollout_steps`` schedule with ``model`` as it is,
    and per window the state at one random step i >= 1 as input at t_i (target x_0). Trained on
    forward-noised inputs alone, the model met states its own earlier steps make only at
    inference, and every later step made the estimate worse."""
    sched, ts = _inference_timesteps(cfg)
    b = len(batch['x'])
    x = batch['mu'] + batch['sigma'] * torch.randn(batch['mu'].shape, generator=gen)
    if len(ts) < 2:
        return {**batch, 'given': torch.ones(b, dtype=torch.bool), 'x_in': x, 't': torch.full((b,), float(ts[0]))}
    pick = torch.randint(1, len(ts), (b,), generator=gen)
    was = model.training
    model.eval()
    states = _chain(model, x, batch['condition'], sched, ts, pick.numpy())
    model.train(was)
    stack = torch.stack(states)                                  # (T, B, H, D)
    x_in = stack[pick, torch.arange(b)]
    t = torch.tensor([float(ts[i]) for i in pick])
    return {**batch, 'given': torch.ones(b, dtype=torch.bool), 'x_in': x_in, 't': t}


def rollout_cache(model: Denoiser, encoder: Encoder, summary: dict, data: WindowData, cfg: DenoiserTrainConfig,
                  rng: np.random.Generator, progress: bool = True) -> dict:
    """Guided training samples as inference makes them: for each window, fresh observations,
    x_T a sample of the encoder's Gaussians, the unguided reverse steps of a T = ``rollout_steps``
    schedule with ``model`` (deterministic DDIM, as at inference) up to the first of s guided
    steps (s drawn from ``rollout_guided``), then the real tracker following that x_t, and the
    condition of the tracked motion. The sample is (tracked x_t, t, condition) -> x_0."""
    from multiprocessing import get_context
    from tqdm import tqdm
    mean, std = np.asarray(summary['mean']), np.asarray(summary['std'])
    picks = rng.choice(len(data.windows), size=min(cfg.cache_windows, len(data.windows)), replace=False)
    drawn = data.draw(rng, cfg.camera, cfg.detector, [data.windows[i] for i in picks], *_landmark_draw(encoder, cfg))
    enc = encode_windows(encoder, summary, drawn)
    n = len(picks)
    sched, ts = _inference_timesteps(cfg)
    s_of = rng.choice(np.asarray(cfg.rollout_guided), size=n)
    first_guided = len(ts) - s_of                      # index of the first guided step
    gen = torch.Generator().manual_seed(int(rng.integers(1 << 31)))
    x = enc['mu'] + enc['sigma'] * torch.randn(enc['mu'].shape, generator=gen)
    model.eval()
    x = _chain(model, x, _plain(enc)['condition'], sched, ts, first_guided)[-1]
    xt = x.numpy().astype(np.float64)
    t_guided = np.array([ts[k] for k in first_guided])
    codec = data.codec
    jobs = [(codec.decode(xt[i] * std + mean, drawn['camera'][i]), drawn['body'][i], cfg.tracker)
            for i in range(n)]
    tracked = np.empty_like(xt)
    grads = np.zeros(xt.shape[:2] + (GRAD_DIM,))
    success = np.zeros(xt.shape[:2], dtype=bool)
    with get_context('fork').Pool(max(1, cfg.workers)) as pool:
        it = pool.imap(_track_window, jobs, chunksize=8)
        for i, (q, ok, coco) in enumerate(tqdm(it, total=n, desc='track rollouts', unit='window',
                                               disable=not progress)):
            cam = drawn['camera'][i]
            scale = float(np.mean(xt[i, :, SCALE] * std[SCALE] + mean[SCALE]))
            tracked[i] = (codec.encode(q, cam, scale=scale) - mean) / std
            grads[i] = reprojection_gradient(cam.to_camera(coco), drawn['keypoints'][i])
            success[i] = ok
    f = torch.float32
    mu = enc['mu'].numpy()
    conds = np.stack([condition(drawn['features'][i], mu[i], grads[i], success[i]) for i in range(n)])
    return {**enc, 'x_in': torch.tensor(tracked, dtype=f), 'condition': torch.tensor(conds, dtype=f),
            't': torch.tensor(t_guided, dtype=f), 'guided': torch.ones(n, dtype=torch.bool),
            'given': torch.ones(n, dtype=torch.bool),
            'success': torch.tensor(success)}


def _cat(parts: list[dict]) -> dict:
    keys = [k for k in parts[0] if k != 'success']
    return {k: torch.cat([p[k] for p in parts]) for k in keys}


def _take(d: dict, idx) -> dict:
    return {k: v[idx] for k, v in d.items() if k != 'success'}


def train_denoiser(data_dir: str | Path, out_dir: str | Path, cfg: DenoiserTrainConfig = DenoiserTrainConfig(),
                   model_cfg: DenoiserConfig = DenoiserConfig(), progress: bool = True) -> dict:
    """Train the denoiser with the trained encoder in ``out_dir``; returns the summary.

    Epochs before ``rollout_after`` of them are unguided only; then the guided samples are rolled
    out with the model as it is (:func:`rollout_cache`, the tracker in the loop) and every later
    epoch mixes them with fresh unguided samples. The checkpoint kept is the best on validation
    after the rollout (on all epochs when there is none)."""
    from tqdm import tqdm
    out = Path(out_dir)
    encoder, enc_summary = load_encoder(out / 'encoder.pt')
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed + 1)
    t0 = time.time()
    data = WindowData(data_dir, ('train',), cfg.window, cfg.window_stride, cfg.max_clips, cfg.mirror)
    try:            # validation: whole validation subjects, as for the encoder
        val_data = WindowData(data_dir, ('val',), cfg.window, cfg.window * 2, cfg.max_clips)
        val_windows = _spread(val_data.windows, cfg.val_windows)
        train_data = data
    except TrainingError:           # none in the data set: a tenth of the training windows
        order = rng.permutation(len(data.windows))
        n_val = max(1, min(len(data.windows) // 10, cfg.val_windows or len(data.windows)))
        val_data, val_windows = data, [data.windows[i] for i in order[:n_val]]
        train_data = _subset(data, [data.windows[i] for i in order[n_val:]])
    n_val = len(val_windows)
    val_plain = _plain(encode_windows(encoder, enc_summary,
                                      val_data.draw(np.random.default_rng(999), cfg.camera, cfg.detector, val_windows,
                                                    *_landmark_draw(encoder, cfg))))
    mean, std = np.asarray(enc_summary['mean']), np.asarray(enc_summary['std'])
    fk = TorchKinematics(mean, std)
    sched = MotionScheduler(cfg.scheduler)
    alphas = torch.tensor(sched.alphas_cumprod, dtype=torch.float32)
    model = Denoiser(model_cfg)
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    lr_sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=cfg.epochs)
    gen = torch.Generator().manual_seed(cfg.seed)
    rollout_epoch = max(1, round(cfg.rollout_after * cfg.epochs)) if cfg.epochs > 1 else cfg.epochs
    # the guided cache is rolled out again half way through the rest, with the model as it is then
    rollout_epochs = sorted({rollout_epoch, (rollout_epoch + cfg.epochs) // 2}) if rollout_epoch < cfg.epochs else []
    cache = val_cache = None
    cache_s = 0.0
    log, best = [], (math.inf, None)
    bar = tqdm(range(cfg.epochs), desc='train denoiser', unit='epoch', disable=not progress)
    for epoch in bar:
        if epoch in rollout_epochs:
            tc = time.time()
            cache = rollout_cache(model, encoder, enc_summary, train_data, cfg, rng, progress)
            val_cache = rollout_cache(model, encoder, enc_summary,
                                      _subset(val_data, val_windows), replace(cfg, cache_windows=n_val),
                                      np.random.default_rng(998), False)
            cache_s += time.time() - tc
            best = (math.inf, None)
        k = min(cfg.plain_windows, len(train_data.windows))
        fresh = [train_data.windows[i] for i in rng.choice(len(train_data.windows), size=k, replace=False)]
        parts = [_plain(encode_windows(encoder, enc_summary, data.draw(rng, cfg.camera, cfg.detector, fresh,
                                                                        *_landmark_draw(encoder, cfg))))]
        if cache is not None:
            parts.append(chain_samples(model, parts[0], cfg, gen))
            parts.append(_take(cache, torch.randperm(len(cache['x']), generator=gen)[:k]))
        T = _cat(parts)
        model.train()
        perm = torch.randperm(len(T['x']), generator=gen)
        sums, count = {}, 0
        for b in range(0, len(perm), cfg.batch):
            idx = perm[b:b + cfg.batch]
            losses = denoiser_losses(model, _take(T, idx), alphas, fk, cfg, gen)
            opt.zero_grad()
            losses['total'].backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), 5.0)
            opt.step()
            for key, v in losses.items():
                sums[key] = sums.get(key, 0.0) + float(v.detach()) * len(idx)
            count += len(idx)
        lr_sched.step()
        row = {'epoch': epoch + 1, **{f'train_{key}': v / count for key, v in sums.items()}}
        model.eval()
        with torch.no_grad():
            val = [val_plain]
            if val_cache is not None:
                val += [chain_samples(model, val_plain, cfg, torch.Generator().manual_seed(997)), val_cache]
            vl = denoiser_losses(model, _cat(val), alphas, fk, cfg, torch.Generator().manual_seed(999))
        row.update({f'val_{key}': float(v) for key, v in vl.items()})
        row['seconds'] = round(time.time() - t0, 1)
        log.append(row)
        _write_log(log, out / 'denoiser_log.csv')       # as it goes: a long training can be followed
        bar.set_postfix(loss=f'{row["train_total"]:.3f}', val=f'{row["val_total"]:.3f}')
        if row['val_total'] < best[0]:
            best = (row['val_total'], {key: v.clone() for key, v in model.state_dict().items()})
    model.load_state_dict(best[1])
    summary = {'model': _jsonable(model_cfg), 'train': _jsonable(cfg),
               'cache_windows': int(len(cache['x'])) if cache is not None else 0,
               'cache_success_rate': float(cache['success'].float().mean()) if cache is not None else float('nan'),
               'cache_seconds': round(cache_s, 1), 'rollout_epoch': rollout_epoch, 'rollout_epochs': rollout_epochs,
               'train_clips': len(data.clips), 'seconds': round(time.time() - t0, 1),
               'best_val_total': best[0], 'first': log[0], 'final': log[-1]}
    torch.save({'state_dict': model.state_dict(), 'config': _jsonable(model_cfg)}, out / 'denoiser.pt')
    (out / 'denoiser.json').write_text(json.dumps(summary, indent=1))
    _write_log(log, out / 'denoiser_log.csv')
    _plot(log, ['train_total', 'val_total', 'train_x0', 'val_x0_guided', 'val_x0_plain'],
          out / 'denoiser_loss.png', 'denoiser losses')
    return summary


def _subset(data: WindowData, windows: list) -> WindowData:
    sub = WindowData.__new__(WindowData)
    sub.__dict__.update(data.__dict__)
    sub.windows = list(windows)
    return sub


def denoiser_losses(model: Denoiser, batch: dict, alphas, fk, cfg: DenoiserTrainConfig, gen) -> dict:
    """x_0 and kinematic losses on a batch of unguided samples (noised afresh toward their
    Gaussians at a uniform timestep, or, ``given``, a state of the model's own reverse chain at
    its timestep) and guided ones (tracked x_t at its timestep; the gradient zeroed in a share
    ``drop_gradient`` of them)."""
    x0 = batch['x']
    b = len(x0)
    guided, given = batch['guided'], batch['given']
    t_new = torch.randint(0, len(alphas), (b,), generator=gen).float()
    eps = batch['mu'] + batch['sigma'] * torch.randn(x0.shape, generator=gen)
    a = alphas[t_new.long()][:, None, None]
    x_plain = a.sqrt() * x0 + (1 - a).sqrt() * eps
    cond = batch['condition'].clone()
    drop = (guided & (torch.rand(b, generator=gen) < cfg.drop_gradient))[:, None, None]
    cond[..., GRADIENT] = torch.where(drop, torch.zeros_like(cond[..., GRADIENT]), cond[..., GRADIENT])
    x_in = torch.where(given[:, None, None], batch['x_in'], x_plain)
    t = torch.where(given, batch['t'], t_new)
    pred = model(x_in, t, cond)
    per = ((pred - x0) ** 2).mean(dim=(1, 2))
    l_x0 = per.mean()
    kin = kinematic_losses(pred, batch, fk, cfg)
    total = l_x0 + kinematic_total(kin)
    ng = guided.sum().clamp_min(1)
    return {'total': total, 'x0': l_x0, **kin,
            'x0_guided': (per * guided).sum() / ng, 'x0_plain': (per * ~guided).sum() / (b - guided.sum()).clamp_min(1)}


def load_denoiser(path: str | Path) -> tuple[Denoiser, dict]:
    path = Path(path)
    if not path.is_file():
        raise TrainingError(f'{path} not found: run `physguide train denoiser` first')
    ckpt = torch.load(path, map_location='cpu', weights_only=True)
    cfg = {'residual': 'x_t'} | dict(ckpt['config'])      # denoisers from before 'residual' corrected x_t
    cfg['dilations'] = tuple(cfg['dilations'])
    model = Denoiser(DenoiserConfig(**cfg))
    model.load_state_dict(ckpt['state_dict'])
    model.eval()
    return model, json.loads(path.with_suffix('.json').read_text())
