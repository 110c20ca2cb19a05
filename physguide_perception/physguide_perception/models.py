"""The two networks (torch; training and export only, inference runs the ONNX files).

* :class:`Encoder` (the paper's VAE encoder, Sec. 3.2): a bidirectional GRU over a window of
  observation features (:mod:`.features`), and optionally of the detector's own 3D keypoints
  (:func:`.features.landmark_features`; zeros when there are none), that outputs, per frame, the mean and log standard
  deviation of a Gaussian over the normalized motion x (:mod:`.motion`). The body-scale
  channel of the mean is averaged over the window (one body per window).
* :class:`Denoiser` F(x_t, t, c_t) (Sec. 3.3): predicts x_0 from a (tracked) noisy motion,
  the timestep and the condition c_t = [observation features (through a linear layer), the
  encoder's mean, reprojection-gradient vectors of the tracked joints (Eq. 12), tracking
  success mask] (:mod:`.guidance`). A
  stack of dilated temporal convolutions with the timestep embedding added; the output is a
  correction added to the encoder's mean (``residual`` 'prior'; the models before it corrected
  x_t, 'x_t'), so the denoiser refines the encoder's estimate rather than rebuilding it.

Shapes: B windows, H frames, D = MOTION_DIM, F = FEATURE_DIM, C = condition size.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import nn

from .features import FEATURE_DIM, LANDMARK_DIM
from .guidance import GRAD_DIM
from .motion import MOTION_DIM, SCALE


@dataclass(frozen=True)
class EncoderConfig:
    """Architecture of :class:`Encoder` (saved beside every checkpoint and in model.json)."""

    feature_dim: int = FEATURE_DIM   #: per-frame input size
    motion_dim: int = MOTION_DIM     #: size of x
    landmark_dim: int = LANDMARK_DIM  #: per-frame size of the optional 3D-keypoint input (0: none)
    embed: int = 128                 #: input projection width
    hidden: int = 128                #: GRU hidden size per direction
    layers: int = 2                  #: GRU layers
    min_log_std: float = -6.0        #: clamp of the predicted log standard deviation
    max_log_std: float = 1.0


@dataclass(frozen=True)
class DenoiserConfig:
    """Architecture of :class:`Denoiser`."""

    motion_dim: int = MOTION_DIM     #: size of x
    feature_dim: int = FEATURE_DIM   #: observation features in the condition
    feature_embed: int = 64          #: linear embedding of the features (the paper's image-feature layer)
    prior_dim: int = MOTION_DIM      #: the encoder's mean in the condition
    grad_dim: int = GRAD_DIM         #: reprojection-gradient vector per frame
    width: int = 192                 #: channels of the temporal convolutions
    kernel: int = 3                  #: temporal kernel size
    dilations: tuple = (1, 2, 4, 1)  #: one residual block per entry
    time_embed: int = 64             #: sinusoidal timestep embedding size
    num_train_timesteps: int = 1000  #: t is divided by this before embedding
    residual: str = 'prior'          #: the prediction is this plus the network's output: 'prior' (the
                                     #: encoder's mean in c_t; the output layer starts at zero, so an
                                     #: untrained denoiser returns the encoder's estimate) or 'x_t'


class Encoder(nn.Module):
    def __init__(self, config: EncoderConfig = EncoderConfig()):
        super().__init__()
        self.config = config
        self.inp = nn.Sequential(nn.Linear(config.feature_dim + config.landmark_dim, config.embed), nn.ReLU())
        self.gru = nn.GRU(config.embed, config.hidden, num_layers=config.layers, batch_first=True,
                          bidirectional=True)
        self.out = nn.Linear(2 * config.hidden, 2 * config.motion_dim)

    def forward(self, features: torch.Tensor, landmarks: torch.Tensor | None = None):
        """features (B, H, F) [, landmarks (B, H, L): :func:`.features.landmark_features`; none:
        zeros, 2D alone] -> mean (B, H, D), log_std (B, H, D) over normalized x."""
        if self.config.landmark_dim:
            if landmarks is None:
                landmarks = features.new_zeros(features.shape[:-1] + (self.config.landmark_dim,))
            features = torch.cat([features, landmarks], dim=-1)
        h, _ = self.gru(self.inp(features))
        mean, log_std = self.out(h).chunk(2, dim=-1)
        scale = mean[..., SCALE:SCALE + 1].mean(dim=1, keepdim=True).expand_as(mean[..., SCALE:SCALE + 1])
        mean = torch.cat([mean[..., :SCALE], scale, mean[..., SCALE + 1:]], dim=-1)
        c = self.config
        return mean, log_std.clamp(c.min_log_std, c.max_log_std)


def timestep_embedding(t: torch.Tensor, dim: int) -> torch.Tensor:
    """(B,) timesteps in [0, 1] -> (B, dim) sinusoidal embedding."""
    half = dim // 2
    freqs = torch.exp(-math.log(1000.0) * torch.arange(half, dtype=torch.float32) / half)
    args = t[:, None] * 1000.0 * freqs[None, :]
    return torch.cat([torch.sin(args), torch.cos(args)], dim=-1)


class _Block(nn.Module):
    def __init__(self, width: int, kernel: int, dilation: int):
        super().__init__()
        pad = dilation * (kernel - 1) // 2
        self.conv1 = nn.Conv1d(width, width, kernel, padding=pad, dilation=dilation)
        self.conv2 = nn.Conv1d(width, width, 1)
        self.act = nn.SiLU()

    def forward(self, h):
        return h + self.conv2(self.act(self.conv1(self.act(h))))


class Denoiser(nn.Module):
    def __init__(self, config: DenoiserConfig = DenoiserConfig()):
        super().__init__()
        self.config = config
        c = config
        self.feat = nn.Linear(c.feature_dim, c.feature_embed)
        self.inp = nn.Linear(c.motion_dim + c.feature_embed + c.prior_dim + c.grad_dim + 1, c.width)
        self.time = nn.Sequential(nn.Linear(c.time_embed, c.width), nn.SiLU(), nn.Linear(c.width, c.width))
        self.blocks = nn.ModuleList(_Block(c.width, c.kernel, d) for d in c.dilations)
        self.out = nn.Sequential(nn.SiLU(), nn.Linear(c.width, c.motion_dim))
        if c.residual not in ('prior', 'x_t'):
            raise ValueError(f"residual must be 'prior' or 'x_t', got {c.residual!r}")
        if c.residual == 'prior':
            nn.init.zeros_(self.out[1].weight)
            nn.init.zeros_(self.out[1].bias)

    def forward(self, x_t: torch.Tensor, t: torch.Tensor, condition: torch.Tensor) -> torch.Tensor:
        """x_t (B, H, D), t (B,) float timesteps, condition (B, H, C) -> predicted x_0 (B, H, D)."""
        c = self.config
        feats = condition[..., :c.feature_dim]
        rest = condition[..., c.feature_dim:]
        h = self.inp(torch.cat([x_t, self.feat(feats), rest], dim=-1))               # (B, H, W)
        h = h + self.time(timestep_embedding(t / c.num_train_timesteps, c.time_embed))[:, None, :]
        h = h.transpose(1, 2)                                                        # (B, W, H)
        for block in self.blocks:
            h = block(h)
        base = x_t if c.residual == 'x_t' else rest[..., :c.prior_dim]
        return base + self.out(h.transpose(1, 2))


def widen_encoder_input(state: dict, old: EncoderConfig, new: EncoderConfig) -> dict:
    """A state dict of an encoder with ``old``'s input made to fit ``new`` (more 3D-keypoint
    inputs): the new input columns start at zero, so the widened encoder computes exactly what the
    old one did until training teaches it to use them."""
    if (old.feature_dim, old.embed) != (new.feature_dim, new.embed) or old.landmark_dim > new.landmark_dim:
        raise ValueError(f'cannot widen an encoder input of {old.feature_dim}+{old.landmark_dim} to '
                         f'{new.feature_dim}+{new.landmark_dim}')
    out = dict(state)
    w = state['inp.0.weight']
    grown = w.new_zeros((w.shape[0], new.feature_dim + new.landmark_dim))
    grown[:, :w.shape[1]] = w
    out['inp.0.weight'] = grown
    return out
