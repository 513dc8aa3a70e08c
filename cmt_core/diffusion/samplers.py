"""Pick a sampler by name. The algorithms live one per file: :mod:`.ddpm`, :mod:`.ddim`."""

from __future__ import annotations

from typing import Literal, Union

from .config import SchedulerConfig
from .ddim import DDIMScheduler
from .ddpm import DDPMScheduler

SamplerName = Literal["ddpm", "ddim"]
Sampler = Union[DDPMScheduler, DDIMScheduler]

#: Steps used when a caller gives none: the paper's T for DDPM, 50 for DDIM.
DEFAULT_STEPS: dict[str, int | None] = {"ddpm": None, "ddim": 50}


def make_sampler(name: SamplerName, config: SchedulerConfig, steps: int | None = None, eta: float = 0.0) -> Sampler:
    """A sampler over the training schedule ``config`` with ``steps`` denoising steps.

    ``ddpm``: ``steps`` defaults to T (the paper's sampler). ``ddim``: defaults to 50;
    ``eta`` = 0 is deterministic given the initial noise.
    """
    if name == "ddpm":
        sampler: Sampler = DDPMScheduler(config)
        sampler.set_timesteps(steps or config.num_train_timesteps)
        return sampler
    if name == "ddim":
        sampler = DDIMScheduler(config, eta=eta)
        sampler.set_timesteps(steps or min(DEFAULT_STEPS["ddim"], config.num_train_timesteps))
        return sampler
    raise ValueError(f"unknown sampler {name!r}; use 'ddpm' or 'ddim'")
