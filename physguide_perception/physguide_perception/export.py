"""ONNX export of the trained networks, and the torch / onnxruntime parity check (torch needed).

``export(models_dir, out_dir)`` writes ``encoder.onnx``, ``denoiser.onnx`` and ``model.json``
(everything inference needs: both architectures, the scheduler, the motion normalization, the
training window, file hashes and a training summary). :mod:`.runtime` reads them with
onnxruntime alone.
"""

from __future__ import annotations

import hashlib
import json
import warnings
from pathlib import Path

import numpy as np
import torch

from .features import FEATURE_DIM, LANDMARK_DIM
from .guidance import CONDITION_DIM
from .motion import MOTION_DIM
from .training import load_denoiser, load_encoder

FORMAT = 'physguide-motion-1'
OPSET = 17


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def fixed_inputs(frames: int = 16, seed: int = 0) -> dict:
    """Deterministic inputs for the parity check."""
    rng = np.random.default_rng(seed)
    return {'features': rng.normal(0, 1, (1, frames, FEATURE_DIM)).astype(np.float32),
            'landmarks': rng.normal(0, 1, (1, frames, LANDMARK_DIM)).astype(np.float32),
            'x_t': rng.normal(0, 1, (1, frames, MOTION_DIM)).astype(np.float32),
            't': np.array([500.0], dtype=np.float32),
            'condition': rng.normal(0, 1, (1, frames, CONDITION_DIM)).astype(np.float32)}


def encoder_inputs(encoder, x: dict) -> tuple:
    """The encoder's inputs from :func:`fixed_inputs`: the features, and the 3D-keypoint features
    when the encoder takes them."""
    dim = encoder.config.landmark_dim
    feats = torch.from_numpy(x['features'])
    return (feats, torch.from_numpy(x['landmarks'][..., :dim])) if dim else (feats,)


def export(models_dir: str | Path, out_dir: str | Path) -> dict:
    """Export both networks; returns model.json's content (also written)."""
    models, out = Path(models_dir), Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    encoder, enc = load_encoder(models / 'encoder.pt')
    denoiser, den = load_denoiser(models / 'denoiser.pt')
    x = fixed_inputs()
    with warnings.catch_warnings():
        warnings.simplefilter('ignore')
        inputs = encoder_inputs(encoder, x)
        names = ['features', 'landmarks'][:len(inputs)]
        torch.onnx.export(encoder, inputs, str(out / 'encoder.onnx'),
                          input_names=names, output_names=['mean', 'log_std'],
                          dynamic_axes={**{n: {1: 'frames'} for n in names}, 'mean': {1: 'frames'},
                                        'log_std': {1: 'frames'}},
                          opset_version=OPSET, dynamo=False)
        torch.onnx.export(denoiser, (torch.from_numpy(x['x_t']), torch.from_numpy(x['t']),
                                     torch.from_numpy(x['condition'])), str(out / 'denoiser.onnx'),
                          input_names=['x_t', 't', 'condition'], output_names=['x0'],
                          dynamic_axes={'x_t': {0: 'batch', 1: 'frames'}, 't': {0: 'batch'},
                                        'condition': {0: 'batch', 1: 'frames'}, 'x0': {0: 'batch', 1: 'frames'}},
                          opset_version=OPSET, dynamo=False)
    meta = {
        'format': FORMAT,
        'window': enc['train']['window'],
        'encoder': enc['model'], 'denoiser': den['model'], 'scheduler': den['train']['scheduler'],
        'mean': enc['mean'], 'std': enc['std'],
        'files': {'encoder.onnx': _sha(out / 'encoder.onnx'), 'denoiser.onnx': _sha(out / 'denoiser.onnx')},
        'training': {
            'encoder': {k: enc[k] for k in ('train_clips', 'train_frames', 'train_windows', 'seconds')}
            | {'seed': enc['train']['seed'], 'epochs': enc['train']['epochs'],
               'val_mpjpe_mm': round(enc['final']['val_mpjpe_mm'], 1)},
            'denoiser': {k: den[k] for k in ('cache_windows', 'cache_success_rate', 'cache_seconds', 'seconds')}
            | {'seed': den['train']['seed'], 'epochs': den['train']['epochs'],
               'val_mpjpe_mm': round(den['final']['val_mpjpe_mm'], 1)},
        },
    }
    (out / 'model.json').write_text(json.dumps(meta, indent=1))
    return meta


def parity(models_dir: str | Path, onnx_dir: str | Path, frames: int = 16) -> dict:
    """Max absolute difference between torch and onnxruntime outputs on :func:`fixed_inputs`."""
    from .runtime import MotionModels
    encoder, _ = load_encoder(Path(models_dir) / 'encoder.pt')
    denoiser, _ = load_denoiser(Path(models_dir) / 'denoiser.pt')
    rt = MotionModels(onnx_dir)
    x = fixed_inputs(frames)
    with torch.no_grad():
        inputs = encoder_inputs(encoder, x)
        mean, log_std = encoder(*inputs)
        x0 = denoiser(torch.from_numpy(x['x_t']), torch.from_numpy(x['t']), torch.from_numpy(x['condition']))
    o_mean, o_log_std = rt.encode_raw(*(t.numpy() for t in inputs))
    o_x0 = rt.denoise_raw(x['x_t'], x['t'], x['condition'])
    return {'encoder_mean': float(np.abs(mean.numpy() - o_mean).max()),
            'encoder_log_std': float(np.abs(log_std.numpy() - o_log_std).max()),
            'denoiser_x0': float(np.abs(x0.numpy() - o_x0).max())}
