"""DDIM sampler (Song et al. 2021): few deterministic steps with the same trained model.

x0_hat = (z_t - sqrt(1 - abar_t) eps) / sqrt(abar_t)
z_prev = sqrt(abar_prev) x0_hat + sqrt(1 - abar_prev - sigma^2) eps + sigma noise,
sigma = eta sqrt((1 - abar_prev)/(1 - abar_t)) sqrt(1 - abar_t/abar_prev); eta = 0 is
deterministic. abar after the last step is 1 ("set_alpha_to_one").
"""

from __future__ import annotations

import torch
from torch import Tensor

from .config import SchedulerConfig
from .schedule import SchedulerOutput, StridedScheduler, randn_like


class DDIMScheduler(StridedScheduler):
    """DDIM sampler over the training schedule: ``set_timesteps(50)`` then ``step``."""

    def __init__(self, config: SchedulerConfig = SchedulerConfig(), eta: float = 0.0):
        self.eta = float(eta)
        super().__init__(config, 50)

    def step(self, model_output: Tensor, t: int, sample: Tensor, generator: torch.Generator | None = None) -> SchedulerOutput:
        t = int(t)
        abar_t = self.schedule.abar(t)
        abar_prev = self.schedule.abar(self.previous_timestep(t))
        eps = model_output
        x0 = (sample - (1.0 - abar_t) ** 0.5 * eps) / abar_t ** 0.5
        if self.config.clip_sample:
            x0 = x0.clamp(-1.0, 1.0)
            eps = (sample - abar_t ** 0.5 * x0) / (1.0 - abar_t) ** 0.5
        sigma = 0.0
        if self.eta > 0:
            sigma = self.eta * ((1 - abar_prev) / (1 - abar_t) * (1 - abar_t / abar_prev)) ** 0.5
        direction = max(1.0 - abar_prev - sigma**2, 0.0) ** 0.5 * eps
        prev = abar_prev ** 0.5 * x0 + direction
        if sigma > 0:
            prev = prev + sigma * randn_like(sample, generator)
        return SchedulerOutput(prev_sample=prev, pred_original_sample=x0)
