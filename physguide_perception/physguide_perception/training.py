"""Training of the encoder and the denoiser (torch, CPU).

Data: windows of H frames from the built data set (``physguide data build``), split by subject.
Every epoch of the encoder re-draws the observations: a random camera per window
(:class:`~physguide_physics.synth.CameraSampler`) and the detector-error model
(:class:`~physguide_physics.synth.DetectorErrorModel`), seeded by the config's seed and the epoch.

Encoder losses (the paper's Eq. 4 to 9): motion (normalized x, on a reparameterised sample
x = mu + sigma n), shape (body scale), joints (pelvis-relative joint positions in the camera
frame, forward kinematics of the window's body), reprojection (COCO sites against the
detections, confidence-weighted, per-keypoint error capped), all three on the mean, and KL to
N(0, I); plus a Gaussian likelihood term on x, so that sigma says how far mu is off (with the
sample loss alone sigma collapses to nothing, and Eq. 10's noise with it), and two terms the
paper's losses lack and a single camera needs: the root position in the camera frame (in the
normalized motion the depth is one channel of 136, and pelvis-relative joints ignore it) and
joint velocities (the estimate jitters without them).

Denoiser (Eq. 13, 14): x_0 loss plus the same joint, root, velocity and reprojection losses on
the prediction.
The tracker in the loop is expensive, so it runs once, before training, over a cache of windows
(``cache_windows``): for each, the frozen encoder's Gaussians on fresh observations, a random
timestep t, x_t noised toward those Gaussians (Eq. 10), the real tracker following x_t (the
subject's humanoid, 480 Hz), and the condition from the tracked motion (:mod:`.guidance`).

Bodies: joint angles are relative to each subject's built humanoid (its rest posture is the
subject's average one, see :mod:`physguide_physics.dataset`), so forward kinematics in the losses
uses the window's own body; the body scale channel is learned from the shape loss.
Training batches mix these guided samples (the gradient zeroed in a share ``drop_gradient`` of
them, so the model also knows guidance by the tracked motion alone) with unguided samples
noised afresh from the cache's Gaussians (condition without physics: zeros).

Outputs in ``out``: ``<name>.pt`` (state dict and config), ``<name>.json`` (configs,
normalization, training summary), ``<name>_log.csv`` (per epoch), ``<name>_loss.png``.
"""

from __future__ import annotations

import csv
import json
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch

from physguide_physics.humanoid import BodyDims, build_humanoid
from physguide_physics.synth import CameraSampler, DetectorErrorModel, observe
from physguide_physics.tracker import Tracker, TrackerConfig

from .diffusion import MotionScheduler, SchedulerConfig
from .features import observation_features
from .guidance import condition, reprojection_gradient
from .models import Denoiser, DenoiserConfig, Encoder, EncoderConfig
from .motion import LOCAL_ROT, REFERENCE_HEIGHT, ROOT_ROT, SCALE, Kinematics, MotionCodec, body_tree


class TrainingError(RuntimeError):
    """Training cannot run (missing data set, empty split, bad checkpoint)."""


@dataclass(frozen=True)
class EncoderTrainConfig:
    """Training of the encoder."""

    window: int = 16                 #: frames per window (H)
    window_stride: int = 8           #: start of one training window every this many frames
    epochs: int = 40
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
    w_nll: float = 0.1               #: Gaussian likelihood of x under N(mu, sigma): keeps sigma calibrated
    reproj_cap: float = 0.1          #: per-keypoint reprojection error cap (normalized coordinates)
    seed: int = 0
    max_clips: int = 0               #: use at most this many training clips (0: all; smoke runs)
    camera: CameraSampler = field(default_factory=CameraSampler)
    detector: DetectorErrorModel = field(default_factory=DetectorErrorModel)


@dataclass(frozen=True)
class DenoiserTrainConfig:
    """Training of the denoiser."""

    window: int = 16
    window_stride: int = 4
    cache_windows: int = 6000        #: windows tracked once for the guided samples
    epochs: int = 60
    batch: int = 64
    lr: float = 1e-3
    weight_decay: float = 1e-5
    guided_fraction: float = 0.6     #: share of each batch that are tracked (guided) samples
    drop_gradient: float = 0.2       #: share of guided samples whose gradient is zeroed
    w_joint: float = 400.0
    w_root: float = 100.0
    w_vel: float = 1000.0
    w_reproj: float = 1000.0
    reproj_cap: float = 0.1
    seed: int = 1
    max_clips: int = 0
    workers: int = 2                 #: processes tracking the cache
    camera: CameraSampler = field(default_factory=CameraSampler)
    detector: DetectorErrorModel = field(default_factory=DetectorErrorModel)
    tracker: TrackerConfig = field(default_factory=TrackerConfig)
    scheduler: SchedulerConfig = field(default_factory=SchedulerConfig)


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
                 max_clips: int = 0):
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
            joints, coco = Kinematics(model)(clip['qpos'].astype(np.float64))
            height = float(index['bodies'][clip['body']]['height_m'])
            tree = body_tree(model)
            self.clips.append({'id': e['clip'], 'qpos': clip['qpos'].astype(np.float64), 'joints': joints,
                               'coco': coco, 'contacts': clip['contacts'], 'height': height,
                               'body': str(root / 'bodies' / f'{clip["body"]}.json'),
                               'offsets': np.concatenate([tree['offsets'], tree['joint_offset'],
                                                          tree['coco_offset']])})
        self.windows = [(i, s) for i, c in enumerate(self.clips)
                        for s in range(0, len(c['qpos']) - window + 1, stride)]

    @property
    def frames(self) -> int:
        return sum(len(c['qpos']) for c in self.clips)

    def draw(self, rng: np.random.Generator, cameras: CameraSampler, detector: DetectorErrorModel,
             windows=None) -> dict:
        """Observations of ``windows`` (default all): arrays stacked over windows."""
        out = {k: [] for k in ('features', 'keypoints', 'x', 'joints', 'qpos', 'height', 'offsets', 'camera',
                               'window', 'body')}
        for i, s in (self.windows if windows is None else windows):
            c = self.clips[i]
            sl = slice(s, s + self.window)
            cam = cameras.sample(rng, c['qpos'][s, :3])
            obs = observe(c['coco'][sl], cam, rng, detector)
            feats, kp = observation_features(obs.keypoints, cam, c['height'] / REFERENCE_HEIGHT)
            out['features'].append(feats)
            out['keypoints'].append(kp)
            out['x'].append(self.codec.encode(c['qpos'][sl], cam, scale=c['height'] / REFERENCE_HEIGHT))
            out['joints'].append(cam.to_camera(c['joints'][sl]))
            out['qpos'].append(c['qpos'][sl])
            out['height'].append(c['height'])
            out['offsets'].append(c['offsets'])
            out['body'].append(c['body'])
            out['camera'].append(cam)
            out['window'].append((i, s))
        return {k: (np.asarray(v) if k not in ('camera', 'window', 'body') else v) for k, v in out.items()}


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
    return {'joint': w_joint * l_joint, 'root': cfg.w_root * l_root, 'vel': cfg.w_vel * l_vel,
            'reproj': w_reproj * l_reproj, 'mpjpe_mm': 1000.0 * mpjpe,
            'root_mm': 1000.0 * (joints[..., 0, :] - gt[..., 0, :]).norm(dim=-1).mean()}


def _tensors(d: dict, mean: np.ndarray, std: np.ndarray, idx=None) -> dict:
    sel = (lambda a: a) if idx is None else (lambda a: a[idx])
    f = torch.float32
    return {'features': torch.tensor(sel(d['features']), dtype=f),
            'x': torch.tensor((sel(d['x']) - mean) / std, dtype=f),
            'joints': torch.tensor(sel(d['joints']), dtype=f),
            'keypoints': torch.tensor(sel(d['keypoints']), dtype=f),
            'offsets': torch.tensor(sel(d['offsets']), dtype=f)}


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
    with path.open('w', newline='') as fh:
        w = csv.DictWriter(fh, fieldnames=list(log[0]))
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
    train = WindowData(data_dir, ('train',), cfg.window, cfg.window_stride, cfg.max_clips)
    try:
        val = WindowData(data_dir, ('val',), cfg.window, cfg.window * 2, cfg.max_clips)
        val_windows = None
    except TrainingError:          # a data set without validation subjects: every 10th training window
        val, val_windows = train, train.windows[::10]
    first = train.draw(rng, cfg.camera, cfg.detector)
    mean, std = normalization(first['x'])
    fk = TorchKinematics(mean, std)
    val_t = _tensors(val.draw(np.random.default_rng(12345), cfg.camera, cfg.detector, val_windows), mean, std)
    model = Encoder(model_cfg)
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=cfg.epochs)
    log, best = [], (math.inf, None)
    bar = tqdm(range(cfg.epochs), desc='train encoder', unit='epoch', disable=not progress)
    for epoch in bar:
        drawn = first if epoch == 0 else train.draw(rng, cfg.camera, cfg.detector)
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
        bar.set_postfix(loss=f'{row["train_total"]:.3f}', val_mpjpe=f'{row["val_mpjpe_mm"]:.1f}mm')
        if row['val_total'] < best[0]:
            best = (row['val_total'], {k: v.clone() for k, v in model.state_dict().items()})
    model.load_state_dict(best[1])
    summary = {'model': _jsonable(model_cfg), 'train': _jsonable(cfg), 'mean': mean.tolist(), 'std': std.tolist(),
               'train_clips': len(train.clips), 'train_frames': train.frames, 'train_windows': len(train.windows),
               'val_clips': len(val.clips), 'seconds': round(time.time() - t0, 1),
               'best_val_total': best[0], 'first': log[0], 'final': log[-1]}
    torch.save({'state_dict': model.state_dict(), 'config': _jsonable(model_cfg)}, out / 'encoder.pt')
    (out / 'encoder.json').write_text(json.dumps(summary, indent=1))
    _write_log(log, out / 'encoder_log.csv')
    _plot(log, ['train_total', 'val_total', 'train_motion', 'train_joint', 'train_root', 'train_vel', 'train_reproj'],
          out / 'encoder_loss.png', 'encoder losses')
    return summary


def encoder_losses(model: Encoder, batch: dict, fk: TorchKinematics, cfg: EncoderTrainConfig,
                   sample: bool = True) -> dict:
    mean, log_std = model(batch['features'])
    std = log_std.exp()
    x = mean + std * torch.randn_like(std) if sample else mean
    l_motion = ((x - batch['x']) ** 2).mean()
    l_nll = (0.5 * ((batch['x'] - mean) / std) ** 2 + log_std).mean()
    scale_gt = fk.denorm(batch['x'])[..., SCALE]
    l_shape = ((fk.denorm(mean)[..., SCALE] - scale_gt) ** 2).mean()
    kin = kinematic_losses(mean, batch, fk, cfg)
    l_kl = 0.5 * (mean ** 2 + std ** 2 - 1.0 - 2.0 * log_std).mean()
    total = (cfg.w_motion * l_motion + cfg.w_nll * l_nll + cfg.w_shape * l_shape + kin['joint'] + kin['root']
             + kin['vel'] + kin['reproj'] + cfg.w_kl * l_kl)
    return {'total': total, 'motion': l_motion, 'nll': l_nll, 'shape': l_shape, 'kl': l_kl, **kin}


def load_encoder(path: str | Path) -> tuple[Encoder, dict]:
    """A trained encoder and its summary (configs, normalization)."""
    path = Path(path)
    if not path.is_file():
        raise TrainingError(f'{path} not found: run `physguide train encoder` first')
    ckpt = torch.load(path, map_location='cpu', weights_only=True)
    model = Encoder(EncoderConfig(**ckpt['config']))
    model.load_state_dict(ckpt['state_dict'])
    model.eval()
    return model, json.loads(path.with_suffix('.json').read_text())


# --- denoiser: tracked cache ----------------------------------------------------------------------
_TRACKERS: dict = {}


def subject_humanoid(body_json: str | Path):
    """The humanoid of a built body (``bodies/<body>.json`` of the data set)."""
    spec = json.loads(Path(body_json).read_text())
    dims = BodyDims(float(spec['height']), float(spec['mass']),
                    {k: np.asarray(v, dtype=np.float64) for k, v in spec['offsets'].items()})
    return build_humanoid(dims)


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


def build_tracked_cache(encoder: Encoder, summary: dict, data: WindowData, cfg: DenoiserTrainConfig,
                        progress: bool = True) -> dict:
    """Guided training samples: encoder Gaussians, x_t, tracked x_t and its condition."""
    from multiprocessing import get_context
    from tqdm import tqdm
    rng = np.random.default_rng(cfg.seed)
    mean, std = np.asarray(summary['mean']), np.asarray(summary['std'])
    picks = rng.choice(len(data.windows), size=min(cfg.cache_windows, len(data.windows)), replace=False)
    drawn = data.draw(rng, cfg.camera, cfg.detector, [data.windows[i] for i in picks])
    with torch.no_grad():
        mu, log_std = encoder(torch.tensor(drawn['features'], dtype=torch.float32))
    mu, sig = mu.numpy().astype(np.float64), np.exp(log_std.numpy().astype(np.float64))
    sched = MotionScheduler(cfg.scheduler)
    n = len(picks)
    t = rng.integers(0, cfg.scheduler.num_train_timesteps, n)
    x0 = (drawn['x'] - mean) / std
    eps = mu + sig * rng.standard_normal(mu.shape)
    xt = np.stack([sched.add_noise(x0[i], eps[i], int(t[i])) for i in range(n)])
    codec = data.codec
    jobs = [(codec.decode(xt[i] * std + mean, drawn['camera'][i]), drawn['body'][i], cfg.tracker)
            for i in range(n)]
    tracked = np.empty_like(xt)
    grads = np.zeros(xt.shape[:2] + (51,))
    success = np.zeros(xt.shape[:2], dtype=bool)
    ctx = get_context('fork')
    with ctx.Pool(max(1, cfg.workers)) as pool:
        it = pool.imap(_track_window, jobs, chunksize=8)
        for i, (q, ok, coco) in enumerate(tqdm(it, total=n, desc='track cache', unit='window',
                                               disable=not progress)):
            cam = drawn['camera'][i]
            scale = float(np.mean(xt[i, :, SCALE] * std[SCALE] + mean[SCALE]))
            tracked[i] = (codec.encode(q, cam, scale=scale) - mean) / std
            grads[i] = reprojection_gradient(cam.to_camera(coco), drawn['keypoints'][i])
            success[i] = ok
    conds = np.stack([condition(drawn['features'][i], grads[i], success[i]) for i in range(n)])
    return {'features': drawn['features'], 'keypoints': drawn['keypoints'], 'joints': drawn['joints'],
            'offsets': drawn['offsets'],
            'x': drawn['x'], 'mu': mu, 'sigma': sig, 't': t, 'tracked': tracked, 'condition': conds,
            'success': success}


def train_denoiser(data_dir: str | Path, out_dir: str | Path, cfg: DenoiserTrainConfig = DenoiserTrainConfig(),
                   model_cfg: DenoiserConfig = DenoiserConfig(), progress: bool = True) -> dict:
    """Train the denoiser with the trained encoder in ``out_dir``; returns the summary."""
    from tqdm import tqdm
    out = Path(out_dir)
    encoder, enc_summary = load_encoder(out / 'encoder.pt')
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed + 1)
    t0 = time.time()
    data = WindowData(data_dir, ('train',), cfg.window, cfg.window_stride, cfg.max_clips)
    cache = build_tracked_cache(encoder, enc_summary, data, cfg, progress)
    cache_s = time.time() - t0
    mean, std = np.asarray(enc_summary['mean']), np.asarray(enc_summary['std'])
    fk = TorchKinematics(mean, std)
    f = torch.float32
    T = {k: torch.tensor(v, dtype=f) for k, v in cache.items() if k not in ('x', 't', 'success')}
    T['x'] = torch.tensor((cache['x'] - mean) / std, dtype=f)
    T['t'] = torch.tensor(cache['t'], dtype=f)
    sched = MotionScheduler(cfg.scheduler)
    alphas = torch.tensor(sched.alphas_cumprod, dtype=f)
    n_val = max(1, len(T['x']) // 10)
    val_idx, train_idx = torch.arange(n_val), torch.arange(n_val, len(T['x']))
    model = Denoiser(model_cfg)
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    lr_sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=cfg.epochs)
    gen = torch.Generator().manual_seed(cfg.seed)
    log, best = [], (math.inf, None)
    bar = tqdm(range(cfg.epochs), desc='train denoiser', unit='epoch', disable=not progress)
    for epoch in bar:
        model.train()
        perm = train_idx[torch.randperm(len(train_idx), generator=gen)]
        sums, count = {}, 0
        for b in range(0, len(perm), cfg.batch):
            idx = perm[b:b + cfg.batch]
            losses = denoiser_losses(model, T, idx, alphas, fk, cfg, gen)
            opt.zero_grad()
            losses['total'].backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), 5.0)
            opt.step()
            for k, v in losses.items():
                sums[k] = sums.get(k, 0.0) + float(v.detach()) * len(idx)
            count += len(idx)
        lr_sched.step()
        row = {'epoch': epoch + 1, **{f'train_{k}': v / count for k, v in sums.items()}}
        model.eval()
        with torch.no_grad():
            vg = torch.Generator().manual_seed(999)
            vl = denoiser_losses(model, T, val_idx, alphas, fk, cfg, vg)
        row.update({f'val_{k}': float(v) for k, v in vl.items()})
        row['seconds'] = round(time.time() - t0, 1)
        log.append(row)
        bar.set_postfix(loss=f'{row["train_total"]:.3f}', val=f'{row["val_total"]:.3f}')
        if row['val_total'] < best[0]:
            best = (row['val_total'], {k: v.clone() for k, v in model.state_dict().items()})
    model.load_state_dict(best[1])
    summary = {'model': _jsonable(model_cfg), 'train': _jsonable(cfg), 'cache_windows': int(len(T['x'])),
               'cache_success_rate': float(cache['success'].mean()), 'cache_seconds': round(cache_s, 1),
               'train_clips': len(data.clips), 'seconds': round(time.time() - t0, 1),
               'best_val_total': best[0], 'first': log[0], 'final': log[-1]}
    torch.save({'state_dict': model.state_dict(), 'config': _jsonable(model_cfg)}, out / 'denoiser.pt')
    (out / 'denoiser.json').write_text(json.dumps(summary, indent=1))
    _write_log(log, out / 'denoiser_log.csv')
    _plot(log, ['train_total', 'val_total', 'train_x0', 'val_x0_guided', 'val_x0_plain'],
          out / 'denoiser_loss.png', 'denoiser losses')
    return summary


def denoiser_losses(model: Denoiser, T: dict, idx, alphas, fk, cfg: DenoiserTrainConfig, gen) -> dict:
    b = len(idx)
    x0 = T['x'][idx]
    guided = torch.rand(b, generator=gen) < cfg.guided_fraction
    # unguided: fresh timestep and fresh noise from the cached Gaussians
    t_new = torch.randint(0, len(alphas), (b,), generator=gen).float()
    eps = T['mu'][idx] + T['sigma'][idx] * torch.randn(x0.shape, generator=gen)
    a = alphas[t_new.long()][:, None, None]
    x_plain = a.sqrt() * x0 + (1 - a).sqrt() * eps
    cond_plain = T['condition'][idx].clone()
    cond_plain[..., -52:] = 0.0
    cond_guided = T['condition'][idx].clone()
    drop = (torch.rand(b, generator=gen) < cfg.drop_gradient)[:, None, None]
    cond_guided[..., -52:-1] = torch.where(drop, torch.zeros_like(cond_guided[..., -52:-1]),
                                           cond_guided[..., -52:-1])
    g = guided[:, None, None]
    x_in = torch.where(g, T['tracked'][idx], x_plain)
    cond = torch.where(g, cond_guided, cond_plain)
    t = torch.where(guided, T['t'][idx], t_new)
    pred = model(x_in, t, cond)
    per = ((pred - x0) ** 2).mean(dim=(1, 2))
    l_x0 = per.mean()
    batch = {'joints': T['joints'][idx], 'keypoints': T['keypoints'][idx], 'offsets': T['offsets'][idx]}
    kin = kinematic_losses(pred, batch, fk, cfg)
    total = l_x0 + kin['joint'] + kin['root'] + kin['vel'] + kin['reproj']
    ng = guided.sum().clamp_min(1)
    return {'total': total, 'x0': l_x0, **kin,
            'x0_guided': (per * guided).sum() / ng, 'x0_plain': (per * ~guided).sum() / (b - guided.sum()).clamp_min(1)}


def load_denoiser(path: str | Path) -> tuple[Denoiser, dict]:
    path = Path(path)
    if not path.is_file():
        raise TrainingError(f'{path} not found: run `physguide train denoiser` first')
    ckpt = torch.load(path, map_location='cpu', weights_only=True)
    cfg = dict(ckpt['config'])
    cfg['dilations'] = tuple(cfg['dilations'])
    model = Denoiser(DenoiserConfig(**cfg))
    model.load_state_dict(ckpt['state_dict'])
    model.eval()
    return model, json.loads(path.with_suffix('.json').read_text())
