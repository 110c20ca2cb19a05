"""Inference of the exported networks with onnxruntime (no torch).

:class:`MotionModels` loads ``model.json``, ``encoder.onnx`` and ``denoiser.onnx`` from a folder
(default: the models shipped in this package, :data:`DEFAULT_MODELS`), checks the files' hashes
and the format, and runs the networks on normalized motion. Sessions use ``threads`` intra-op
threads (default 1: the graph runs several nodes on few cores).
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np

from .diffusion import SchedulerConfig
from .features import FEATURE_DIM, landmark_features
from .guidance import CONDITION_DIM
from .motion import MOTION_DIM

DEFAULT_MODELS = Path(__file__).resolve().parent / 'models'
FORMAT = 'physguide-motion-1'


class ModelError(RuntimeError):
    """The model folder is missing, incomplete, of another format or damaged."""


def read_model_meta(folder: str | Path = DEFAULT_MODELS) -> dict:
    """The ``model.json`` of a model folder, checked for its format (the networks are not opened);
    :class:`ModelError` when it is missing, not JSON or of another format."""
    meta_path = Path(folder) / 'model.json'
    if not meta_path.is_file():
        raise ModelError(f'{meta_path} not found: export models with `physguide train export`')
    try:
        meta = json.loads(meta_path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ModelError(f'{meta_path}: not valid JSON ({err})') from None
    if not isinstance(meta, dict) or meta.get('format') != FORMAT:
        found = meta.get('format') if isinstance(meta, dict) else None
        raise ModelError(f'{meta_path}: format {found!r}, expected {FORMAT!r}')
    return meta


def trained_window(folder: str | Path = DEFAULT_MODELS) -> int | None:
    """The window (frames) the networks of ``folder`` were trained on, from its model.json; None
    when that cannot be read (loading the models then says why)."""
    try:
        return int(read_model_meta(folder)['window'])
    except (ModelError, OSError, KeyError, TypeError, ValueError):
        return None


class MotionModels:
    def __init__(self, folder: str | Path = DEFAULT_MODELS, threads: int = 1):
        import onnxruntime as ort
        folder = Path(folder)
        meta_path = folder / 'model.json'
        meta = read_model_meta(folder)
        for name, sha in meta['files'].items():
            path = folder / name
            if not path.is_file():
                raise ModelError(f'{path} not found')
            if hashlib.sha256(path.read_bytes()).hexdigest() != sha:
                raise ModelError(f'{path}: hash does not match model.json (re-export the models)')
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = threads
        opts.inter_op_num_threads = 1
        opts.log_severity_level = 3
        providers = ['CPUExecutionProvider']
        self.encoder = ort.InferenceSession(str(folder / 'encoder.onnx'), opts, providers=providers)
        self.denoiser = ort.InferenceSession(str(folder / 'denoiser.onnx'), opts, providers=providers)
        self.meta = meta
        self.folder = folder
        self.window = int(meta['window'])
        self.mean = np.asarray(meta['mean'], dtype=np.float64)
        self.std = np.asarray(meta['std'], dtype=np.float64)
        if self.mean.shape != (MOTION_DIM,):
            raise ModelError(f'{meta_path}: normalization has {self.mean.shape} values, expected {MOTION_DIM}')
        self.scheduler_config = SchedulerConfig(**meta['scheduler'])
        #: per-frame size of the encoder's 3D-keypoint input (0: the encoder takes 2D alone)
        self.landmark_dim = int(meta['encoder'].get('landmark_dim', 0))
        if self.landmark_dim and 'landmarks' not in {i.name for i in self.encoder.get_inputs()}:
            raise ModelError(f'{folder / "encoder.onnx"}: model.json declares a 3D-keypoint input, the network has none')

    # -- normalized space ---------------------------------------------------------------------
    def normalize(self, x: np.ndarray) -> np.ndarray:
        return (np.asarray(x) - self.mean) / self.std

    def denormalize(self, xn: np.ndarray) -> np.ndarray:
        return np.asarray(xn) * self.std + self.mean

    # -- networks -----------------------------------------------------------------------------
    def encode_raw(self, features: np.ndarray, landmarks: np.ndarray | None = None):
        """(1, H, 56) float32 [, (1, H, 69) 3D-keypoint features; none: zeros] -> mean, log_std (1, H, D)."""
        feeds = {'features': np.ascontiguousarray(features, np.float32)}
        if self.landmark_dim:
            if landmarks is None:
                landmarks = np.zeros(features.shape[:-1] + (self.landmark_dim,), np.float32)
            feeds['landmarks'] = np.ascontiguousarray(landmarks, np.float32)
        return self.encoder.run(None, feeds)

    def denoise_raw(self, x_t: np.ndarray, t: np.ndarray, condition: np.ndarray) -> np.ndarray:
        """(B, H, D), (B,), (B, H, C) float32 -> x0 (B, H, D)."""
        return self.denoiser.run(None, {'x_t': np.ascontiguousarray(x_t, np.float32),
                                        't': np.ascontiguousarray(t, np.float32),
                                        'condition': np.ascontiguousarray(condition, np.float32)})[0]

    def encode(self, features: np.ndarray, landmarks: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(H, 56) features [, the detector's 3D keypoints (H, 17, 4), NaN where none] -> mean and
        standard deviation (H, D) over normalized x. An encoder without a 3D input ignores them."""
        f = np.asarray(features)
        if f.ndim != 2 or f.shape[1] != FEATURE_DIM:
            raise ValueError(f'features must be (H, {FEATURE_DIM}), got {f.shape}')
        lm = landmark_features(landmarks, len(f))[None] if self.landmark_dim and landmarks is not None else None
        mean, log_std = self.encode_raw(f[None], lm)
        return mean[0].astype(np.float64), np.exp(log_std[0].astype(np.float64))

    def denoise(self, x_t: np.ndarray, t: int, condition: np.ndarray) -> np.ndarray:
        """(H, D) normalized x_t, timestep, (H, C) condition -> predicted normalized x0 (H, D)."""
        return self.denoise_batch(np.asarray(x_t)[None], t, np.asarray(condition)[None])[0]

    def denoise_batch(self, x_t: np.ndarray, t: int, condition: np.ndarray) -> np.ndarray:
        """(B, H, D) normalized x_t, one timestep, (B, H, C) conditions -> predicted normalized x0
        (B, H, D), in one run of the network."""
        if condition.shape[-1] != CONDITION_DIM:
            raise ValueError(f'condition must have {CONDITION_DIM} values per frame, got {condition.shape}')
        return self.denoise_raw(x_t, np.full(len(x_t), float(t)), condition).astype(np.float64)
