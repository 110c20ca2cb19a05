"""Few-step diffusion scheduler for motion windows (ROS-free; numpy or torch arrays).

The forward process of the paper (Eq. 10) noises a clean motion x_0 toward the encoder's
per-frame Gaussians instead of a standard normal:

    x_t = sqrt(alpha_hat_t) x_0 + sqrt(1 - alpha_hat_t) eps,   eps ~ N(mu_theta, sigma_theta)

The denoiser predicts x_0 (not eps). A reverse step from t to the previous inference
timestep is the deterministic DDIM update (Song et al. 2021) written with the predicted x_0:
eps_hat = (x_t - sqrt(alpha_hat_t) x0_hat) / sqrt(1 - alpha_hat_t), then
x_prev = sqrt(alpha_hat_prev) x0_hat + sqrt(1 - alpha_hat_prev) eps_hat (plus, for eta > 0,
fresh noise from the same distribution). Symbols: ``alphas_cumprod[t]`` is alpha_hat_t.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class SchedulerConfig:
    """Hyperparameters of :class:`MotionScheduler` (saved beside every denoiser checkpoint)."""

    num_train_timesteps: int = 1000   #: length of the training noise schedule
    beta_start: float = 1e-4          #: first beta of the linear schedule
    beta_end: float = 0.02            #: last beta of the linear schedule
    schedule: str = 'linear'          #: 'linear' (DDPM) or 'cosine' (Nichol & Dhariwal 2021)
    eta: float = 0.0                  #: DDIM stochasticity: 0 deterministic, 1 DDPM-like


@dataclass
class StepOutput:
    prev_sample: object               #: x_{t_prev}
    pred_original_sample: object      #: x_0 as predicted for this step


class SchedulerError(RuntimeError):
    """The scheduler was used out of order (for example ``step`` before ``set_timesteps``)."""


class MotionScheduler:
    """Noise schedule, training-time ``add_noise`` and inference-time ``step``."""

    def __init__(self, config: SchedulerConfig = SchedulerConfig()):
        n = config.num_train_timesteps
        if n < 2:
            raise ValueError('num_train_timesteps must be at least 2')
        if config.schedule == 'linear':
            betas = np.linspace(config.beta_start, config.beta_end, n, dtype=np.float64)
            self.alphas_cumprod = np.cumprod(1.0 - betas)
        elif config.schedule == 'cosine':
            s = 0.008
            steps = np.arange(n + 1, dtype=np.float64) / n
            f = np.cos((steps + s) / (1 + s) * math.pi / 2) ** 2
            self.alphas_cumprod = np.clip(f[1:] / f[0], 1e-8, 1.0)
        else:
            raise ValueError(f"unknown schedule {config.schedule!r}; use 'linear' or 'cosine'")
        self.config = config
        self._timesteps: np.ndarray | None = None

    # -- inference schedule ---------------------------------------------------------------
    def set_timesteps(self, num_inference_steps: int, start: float = 1.0) -> None:
        """Use ``num_inference_steps`` evenly spaced timesteps from ``start`` of the schedule (1: the
        noisiest) down to 0."""
        n = self.config.num_train_timesteps
        if not 1 <= num_inference_steps <= n:
            raise ValueError(f'num_inference_steps must be within 1..{n}, got {num_inference_steps}')
        if not 0.0 < start <= 1.0:
            raise ValueError(f'start must lie in (0, 1], got {start}')
        first = max(int(round(start * (n - 1))), num_inference_steps - 1)
        self._timesteps = np.round(np.linspace(first, 0, num_inference_steps)).astype(np.int64)

    @property
    def timesteps(self) -> np.ndarray:
        """Inference timesteps, descending; SchedulerError before :meth:`set_timesteps`."""
        if self._timesteps is None:
            raise SchedulerError('call set_timesteps(n) before using the inference schedule')
        return self._timesteps

    def previous_timestep(self, t: int) -> int:
        """The inference timestep after ``t`` (-1 after the last, meaning the clean motion)."""
        ts = list(self.timesteps)
        if int(t) not in ts:
            raise SchedulerError(f'timestep {t} is not in the inference schedule {ts}')
        i = ts.index(int(t))
        return ts[i + 1] if i + 1 < len(ts) else -1

    def _alpha_hat(self, t: int) -> float:
        return 1.0 if t < 0 else float(self.alphas_cumprod[int(t)])

    # -- training -------------------------------------------------------------------------
    def add_noise(self, x0, noise, t: int):
        """x_t of Eq. 10 for clean ``x0`` and ``noise`` drawn from the encoded distribution."""
        a = self._alpha_hat(t)
        return math.sqrt(a) * x0 + math.sqrt(1.0 - a) * noise

    # -- inference ------------------------------------------------------------------------
    def step(self, x0_pred, t: int, sample, noise=None) -> StepOutput:
        """One reverse step from ``sample`` = x_t with the denoiser's ``x0_pred``.

        ``noise`` (same shape, from the encoded distribution) is used only when eta > 0.
        """
        t_prev = self.previous_timestep(t)
        a_t, a_prev = self._alpha_hat(t), self._alpha_hat(t_prev)
        eps = (sample - math.sqrt(a_t) * x0_pred) / math.sqrt(max(1.0 - a_t, 1e-12))
        eta = self.config.eta
        sigma = 0.0
        if eta > 0 and t_prev >= 0:
            sigma = eta * math.sqrt((1 - a_prev) / (1 - a_t) * (1 - a_t / a_prev))
        direction = math.sqrt(max(1.0 - a_prev - sigma ** 2, 0.0)) * eps
        prev = math.sqrt(a_prev) * x0_pred + direction
        if sigma > 0:
            if noise is None:
                raise SchedulerError('eta > 0 needs noise for the step')
            prev = prev + sigma * noise
        return StepOutput(prev, x0_pred)
