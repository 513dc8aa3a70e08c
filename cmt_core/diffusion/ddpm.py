"""DDPM sampler (Ho et al. 2020), the paper's: T ancestral steps (Sec. 3.1).

z_{t-1} = mu_theta(z_t, t) + sigma_t eps, with
mu_theta = 1/sqrt(alpha_t) (z_t - (1 - alpha_t)/sqrt(1 - abar_t) eps_theta)   (paper, Eq. 5)
written in its equivalent posterior form mu = c_0 x0_hat + c_t z_t (so that x0_hat can be
clipped), sigma_t^2 = (1 - abar_{t-1}) / (1 - abar_t) beta_t ("fixed small").
With fewer steps than T the same formulas use abar of the previous *kept* timestep.
"""

from __future__ import annotations

import torch
from torch import Tensor

from .config import SchedulerConfig
from .schedule import SchedulerOutput, StridedScheduler, randn_like


class DDPMScheduler(StridedScheduler):
    """Training noise process and DDPM sampler: ``add_noise`` and ``step(eps, t, z_t)``."""

    def __init__(self, config: SchedulerConfig = SchedulerConfig()):
        super().__init__(config, None)

    def set_timesteps(self, num_inference_steps: int | None = None) -> None:
        """T steps by default (the paper's sampler); fewer gives a strided DDPM."""
        super().set_timesteps(num_inference_steps or self.num_train_timesteps)

    def step(self, model_output: Tensor, t: int, sample: Tensor, generator: torch.Generator | None = None) -> SchedulerOutput:
        """One ancestral step from z_t (``sample``) given eps_theta (``model_output``)."""
        t = int(t)
        prev_t = self.previous_timestep(t)
        abar_t = self.schedule.abar(t)
        abar_prev = self.schedule.abar(prev_t)
        alpha_t = abar_t / abar_prev
        beta_t = 1.0 - alpha_t
        x0 = (sample - (1.0 - abar_t) ** 0.5 * model_output) / abar_t ** 0.5
        if self.config.clip_sample:
            x0 = x0.clamp(-1.0, 1.0)
        c0 = abar_prev ** 0.5 * beta_t / (1.0 - abar_t)
        ct = alpha_t ** 0.5 * (1.0 - abar_prev) / (1.0 - abar_t)
        mean = c0 * x0 + ct * sample
        if prev_t < 0:
            return SchedulerOutput(prev_sample=mean, pred_original_sample=x0)
        variance = max((1.0 - abar_prev) / (1.0 - abar_t) * beta_t, 1e-20)
        prev = mean + variance ** 0.5 * randn_like(sample, generator)
        return SchedulerOutput(prev_sample=prev, pred_original_sample=x0)
