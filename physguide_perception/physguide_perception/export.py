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


def _onnx_weights(model) -> dict:
    from onnx import numpy_helper
    return {t.name: numpy_helper.to_array(t) for t in model.graph.initializer}


def _gru_torch(w: np.ndarray) -> np.ndarray:
    """ONNX GRU gates (z, r, h) along the first axis -> torch's (r, z, n)."""
    z, r, h = np.split(w, 3, axis=0)
    return np.concatenate([r, z, h], axis=0)


def import_models(onnx_dir: str | Path, out_dir: str | Path) -> dict:
    """Both networks of an ONNX model folder (``model.json``, ``encoder.onnx`` and
    ``denoiser.onnx``, as :func:`export` writes them; default the package's shipped models) back as
    torch checkpoints in ``out_dir`` (``encoder.pt``, ``denoiser.pt`` and their summaries), so that
    training can start from them (``physguide train encoder --init``) and a model made of a new
    encoder and the old denoiser can be exported. Returns :func:`parity` of the checkpoints against
    the ONNX files; above 1e-4 the checkpoints are removed and the import fails."""
    from .training import TrainingError
    src, out = Path(onnx_dir), Path(out_dir)
    meta = json.loads((src / 'model.json').read_text())
    out.mkdir(parents=True, exist_ok=True)
    _import_encoder(src, meta, out)
    _import_denoiser(src, meta, out)
    diff = parity(out, src)
    if not max(diff.values()) <= 1e-4:
        for name in ('encoder', 'denoiser'):
            for suffix in ('.pt', '.json'):
                (out / f'{name}{suffix}').unlink(missing_ok=True)
        raise TrainingError(f'{src}: the imported networks differ from onnxruntime: '
                            + ', '.join(f'{k} {v:.2e}' for k, v in diff.items()))
    return diff


def _import_encoder(src: Path, meta: dict, out: Path) -> None:
    """The encoder of an ONNX model folder as ``<out>/encoder.pt`` and ``encoder.json``."""
    import onnx
    from .models import Encoder, EncoderConfig
    from .training import EncoderTrainConfig, TrainingError, _jsonable
    cfg = EncoderConfig(**meta['encoder'])
    model = onnx.load(str(src / 'encoder.onnx'))
    w = _onnx_weights(model)
    linear = [n for n in model.graph.node if n.op_type == 'MatMul' and n.input[1] in w]
    grus = [n for n in model.graph.node if n.op_type == 'GRU']
    if len(linear) != 2 or len(grus) != cfg.layers:
        raise TrainingError(f'{src / "encoder.onnx"}: not the encoder of this version (expected two linear '
                            f'layers and {cfg.layers} GRU layers, found {len(linear)} and {len(grus)})')
    state = {'inp.0.weight': w[linear[0].input[1]].T, 'inp.0.bias': w['inp.0.bias'],
             'out.weight': w[linear[1].input[1]].T, 'out.bias': w['out.bias']}
    for layer, node in enumerate(grus):
        W, R, B = (w[node.input[i]] for i in (1, 2, 3))
        h3 = 3 * cfg.hidden
        for d, suffix in enumerate(('', '_reverse')):
            state[f'gru.weight_ih_l{layer}{suffix}'] = _gru_torch(W[d])
            state[f'gru.weight_hh_l{layer}{suffix}'] = _gru_torch(R[d])
            state[f'gru.bias_ih_l{layer}{suffix}'] = _gru_torch(B[d, :h3])
            state[f'gru.bias_hh_l{layer}{suffix}'] = _gru_torch(B[d, h3:])
    encoder = Encoder(cfg)
    encoder.load_state_dict({k: torch.from_numpy(np.array(v)) for k, v in state.items()})
    trained = meta.get('training', {}).get('encoder', {})
    train = EncoderTrainConfig(window=int(meta['window']),
                               **{k: trained[k] for k in ('seed', 'epochs') if k in trained})
    summary = {'model': _jsonable(cfg), 'train': _jsonable(train),
               'mean': meta['mean'], 'std': meta['std'], 'imported_from': str(src),
               **{k: trained[k] for k in ('train_clips', 'train_frames', 'train_windows', 'seconds') if k in trained},
               'final': {'val_mpjpe_mm': trained.get('val_mpjpe_mm', float('nan'))}}
    torch.save({'state_dict': encoder.state_dict(), 'config': _jsonable(cfg)}, out / 'encoder.pt')
    (out / 'encoder.json').write_text(json.dumps(summary, indent=1))


def _import_denoiser(src: Path, meta: dict, out: Path) -> None:
    """The denoiser of an ONNX model folder as ``<out>/denoiser.pt`` and ``denoiser.json``."""
    import onnx
    from .diffusion import SchedulerConfig
    from .models import Denoiser, DenoiserConfig
    from .training import DenoiserTrainConfig, TrainingError, _jsonable
    cfg = DenoiserConfig(**{**meta['denoiser'], 'dilations': tuple(meta['denoiser']['dilations'])})
    model = onnx.load(str(src / 'denoiser.onnx'))
    w = _onnx_weights(model)
    denoiser = Denoiser(cfg)
    wanted = denoiser.state_dict()
    state = {k: w[k] for k in wanted if k in w}
    # the linear layers exported as MatMul keep no name: in the order of the graph
    unnamed = [k for k in ('feat.weight', 'inp.weight', 'out.1.weight') if k not in state]
    matmuls = [n.input[1] for n in model.graph.node if n.op_type == 'MatMul' and n.input[1] in w]
    if len(matmuls) != len(unnamed) or any(k not in state for k in wanted if k not in unnamed):
        raise TrainingError(f'{src / "denoiser.onnx"}: not the denoiser of this version')
    state.update({k: w[m].T for k, m in zip(unnamed, matmuls)})
    denoiser.load_state_dict({k: torch.from_numpy(np.array(v)) for k, v in state.items()})
    trained = meta.get('training', {}).get('denoiser', {})
    train = DenoiserTrainConfig(window=int(meta['window']), scheduler=SchedulerConfig(**meta['scheduler']),
                                **{k: trained[k] for k in ('seed', 'epochs', 'cache_windows') if k in trained})
    summary = {'model': _jsonable(cfg), 'train': _jsonable(train), 'imported_from': str(src),
               **{k: trained[k] for k in ('cache_windows', 'cache_success_rate', 'cache_seconds', 'seconds')
                  if k in trained},
               'final': {'val_mpjpe_mm': trained.get('val_mpjpe_mm', float('nan'))}}
    torch.save({'state_dict': denoiser.state_dict(), 'config': _jsonable(cfg)}, out / 'denoiser.pt')
    (out / 'denoiser.json').write_text(json.dumps(summary, indent=1))
