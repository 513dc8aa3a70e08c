"""The forward (noising) process q(z_t | x_0), shared by training and every sampler.

Paper Sec. 3.1: q(z_t | x_0) = N(sqrt(abar_t) x_0, (1 - abar_t) I), abar_t = prod_{s<=t} alpha_s.
Timesteps are indices t in [0, T) (the paper's t = 1..T shifted by one), as in diffusers.
The schedule is kept in float64 and cast to the sample's dtype where it is used.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor

from .config import SchedulerConfig


def make_betas(config: SchedulerConfig) -> Tensor:
    """beta_t for t in [0, T), float64 (T,)."""
    n = config.num_train_timesteps
    if n < 1:
        raise ValueError("num_train_timesteps must be >= 1")
    if config.beta_schedule == "linear":
        return torch.linspace(config.beta_start, config.beta_end, n, dtype=torch.float64)
    if config.beta_schedule == "cosine":  # Nichol & Dhariwal 2021, s = 0.008
        s = 0.008
        steps = torch.arange(n + 1, dtype=torch.float64) / n
        f = torch.cos((steps + s) / (1 + s) * math.pi / 2) ** 2
        abar = f / f[0]
        return (1 - abar[1:] / abar[:-1]).clamp(max=0.999)
    raise ValueError(f"unknown beta_schedule {config.beta_schedule!r}")  # pragma: no cover


@dataclass(frozen=True)
class NoiseSchedule:
    """betas, alphas and their cumulative product abar (all float64, shape (T,))."""

    betas: Tensor
    alphas: Tensor
    alphas_cumprod: Tensor

    @classmethod
    def from_config(cls, config: SchedulerConfig) -> "NoiseSchedule":
        betas = make_betas(config)
        alphas = 1.0 - betas
        return cls(betas=betas, alphas=alphas, alphas_cumprod=torch.cumprod(alphas, 0))

    @property
    def num_train_timesteps(self) -> int:
        return int(self.betas.shape[0])

    def abar(self, t: int) -> float:
        """abar_t as a Python float; abar_{-1} = 1 (no noise)."""
        return 1.0 if t < 0 else float(self.alphas_cumprod[t])

    def add_noise(self, x0: Tensor, noise: Tensor, t: Tensor) -> Tensor:
        """z_t = sqrt(abar_t) x0 + sqrt(1 - abar_t) noise.

        x0, noise: (B, ...); t: (B,) integer timesteps in [0, T).
        """
        abar = self.alphas_cumprod.to(x0.device)[t.to(x0.device)].to(x0.dtype)
        abar = abar.view(-1, *([1] * (x0.dim() - 1)))
        return abar.sqrt() * x0 + (1 - abar).sqrt() * noise

    def sample_timesteps(self, batch_size: int, device: torch.device | str = "cpu", generator: torch.Generator | None = None) -> Tensor:
        """t ~ U{0, ..., T-1}: (B,) int64."""
        return torch.randint(0, self.num_train_timesteps, (batch_size,), device=device, generator=generator)


@dataclass(frozen=True)
class SchedulerOutput:
    """What one sampler step returns."""

    prev_sample: Tensor  #: z_{t_prev}, same shape as the sample
    pred_original_sample: Tensor  #: the step's estimate of x_0 (clipped where configured)


def leading_timesteps(num_train_timesteps: int, num_inference_steps: int) -> list[int]:
    """Descending timesteps for a sampler of ``num_inference_steps`` steps.

    ``num_inference_steps = T`` gives T-1, ..., 0; fewer steps take every (T // steps)-th
    timestep starting at 0 ("leading" spacing, as in DDIM).
    """
    if not 1 <= num_inference_steps <= num_train_timesteps:
        raise ValueError(
            f"num_inference_steps must be in [1, {num_train_timesteps}], got {num_inference_steps}"
        )
    stride = num_train_timesteps // num_inference_steps
    return [i * stride for i in range(num_inference_steps)][::-1]


def randn_like(sample: Tensor, generator: torch.Generator | None) -> Tensor:
    """Standard normal noise shaped like ``sample``, drawn from ``generator``."""
    return torch.randn(sample.shape, generator=generator, device=sample.device, dtype=sample.dtype)


class StridedScheduler:
    """What the DDPM and DDIM samplers share: the training schedule, ``add_noise`` and
    descending timesteps a fixed stride apart (``set_timesteps``)."""

    def __init__(self, config: SchedulerConfig, num_inference_steps: int | None):
        """``num_inference_steps``: the default number of steps, at most T; None for T."""
        self.config = config
        self.schedule = NoiseSchedule.from_config(config)
        self.num_train_timesteps = self.schedule.num_train_timesteps
        self.set_timesteps(min(num_inference_steps or self.num_train_timesteps, self.num_train_timesteps))

    def set_timesteps(self, num_inference_steps: int) -> None:
        self.timesteps: list[int] = leading_timesteps(self.num_train_timesteps, num_inference_steps)
        self._stride = self.num_train_timesteps // num_inference_steps

    def add_noise(self, x0: Tensor, noise: Tensor, t: Tensor) -> Tensor:
        """z_t = sqrt(abar_t) x0 + sqrt(1 - abar_t) noise; t (B,)."""
        return self.schedule.add_noise(x0, noise, t)

    def previous_timestep(self, t: int) -> int:
        return t - self._stride
