"""DDPM and DDIM samplers against closed-form properties of the noising process."""

from __future__ import annotations

import math

import pytest
import torch

from cmt_core.diffusion.config import SchedulerConfig
from cmt_core.diffusion.ddim import DDIMScheduler
from cmt_core.diffusion.ddpm import DDPMScheduler
from cmt_core.diffusion.samplers import make_sampler
from cmt_core.diffusion.schedule import NoiseSchedule, leading_timesteps

NO_CLIP = SchedulerConfig(clip_sample=False)


def _x0(seed: int = 0) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    return torch.rand(2, 16, 3, generator=g) * 2 - 1  # data in [-1, 1]


def _oracle(schedule: NoiseSchedule, x0: torch.Tensor):
    """The exact noise of z_t given the true x0: eps = (z_t - sqrt(abar) x0) / sqrt(1 - abar)."""

    def eps(z: torch.Tensor, t: int) -> torch.Tensor:
        abar = schedule.abar(t)
        return (z - abar**0.5 * x0) / (1 - abar) ** 0.5

    return eps


@pytest.mark.parametrize("kind", ["linear", "cosine"])
def test_schedule_is_a_valid_noising_process(kind):
    s = NoiseSchedule.from_config(SchedulerConfig(beta_schedule=kind))
    assert s.num_train_timesteps == 1000
    assert bool((s.betas > 0).all() and (s.betas < 1).all())
    abar = s.alphas_cumprod
    assert bool((abar[1:] < abar[:-1]).all()), "abar must decrease"
    assert abar[0] > 0.99 and abar[-1] < 1e-3
    assert torch.allclose(abar, torch.cumprod(1 - s.betas, 0))


def test_linear_betas_match_ddpm_paper():
    s = NoiseSchedule.from_config(SchedulerConfig())
    assert float(s.betas[0]) == pytest.approx(1e-4)
    assert float(s.betas[-1]) == pytest.approx(0.02)


def test_add_noise_closed_form():
    s = NoiseSchedule.from_config(SchedulerConfig())
    x0, eps = _x0(0), _x0(1)
    t = torch.tensor([0, 999])
    z = s.add_noise(x0, eps, t)
    for i, ti in enumerate(t.tolist()):
        abar = float(s.alphas_cumprod[ti])
        assert torch.allclose(z[i], abar**0.5 * x0[i] + (1 - abar) ** 0.5 * eps[i], atol=1e-6)


def test_add_noise_statistics():
    s = NoiseSchedule.from_config(SchedulerConfig())
    x0 = torch.full((20000,), 0.5)
    t = torch.full((20000,), 500)
    z = s.add_noise(x0[:, None], torch.randn(20000, 1, generator=torch.Generator().manual_seed(0)), t)
    abar = float(s.alphas_cumprod[500])
    assert float(z.mean()) == pytest.approx(abar**0.5 * 0.5, abs=0.02)
    assert float(z.var()) == pytest.approx(1 - abar, rel=0.05)


@pytest.mark.parametrize("t", [0, 1, 250, 999])
def test_ddpm_step_with_exact_noise_recovers_x0(t):
    sched = DDPMScheduler(NO_CLIP)
    x0, eps = _x0(0), _x0(1)
    z = sched.add_noise(x0, eps, torch.full((2,), t))
    out = sched.step(eps, t, z, generator=torch.Generator().manual_seed(0))
    assert torch.allclose(out.pred_original_sample, x0, atol=1e-4)


def test_ddpm_mean_is_the_papers_mu():
    """mu = 1/sqrt(alpha_t) (z_t - (1 - alpha_t)/sqrt(1 - abar_t) eps)  (paper, Sec. 3.1)."""
    sched = DDPMScheduler(NO_CLIP)
    z, eps = _x0(2), _x0(3)
    for t in (1, 10, 500, 999):
        alpha = float(sched.schedule.alphas[t])
        abar = float(sched.schedule.alphas_cumprod[t])
        mu = (z - (1 - alpha) / (1 - abar) ** 0.5 * eps) / alpha**0.5
        g1 = torch.Generator().manual_seed(5)
        g2 = torch.Generator().manual_seed(5)
        out = sched.step(eps, t, z, generator=g1).prev_sample
        abar_prev = float(sched.schedule.alphas_cumprod[t - 1])
        sigma = ((1 - abar_prev) / (1 - abar) * (1 - alpha)) ** 0.5
        expected = mu + sigma * torch.randn(z.shape, generator=g2)
        assert torch.allclose(out, expected, atol=1e-5)


def test_ddpm_last_step_is_deterministic_and_exact():
    sched = DDPMScheduler(SchedulerConfig())
    x0, eps = _x0(0), _x0(1)
    z = sched.add_noise(x0, eps, torch.zeros(2, dtype=torch.long))
    a = sched.step(eps, 0, z, generator=torch.Generator().manual_seed(0)).prev_sample
    b = sched.step(eps, 0, z, generator=torch.Generator().manual_seed(1)).prev_sample
    assert torch.equal(a, b)
    assert torch.allclose(a, x0, atol=1e-5)


def test_ddpm_full_chain_with_oracle_recovers_x0():
    sched = DDPMScheduler(SchedulerConfig())
    assert len(sched.timesteps) == 1000 and sched.timesteps[0] == 999 and sched.timesteps[-1] == 0
    x0 = _x0(0)
    oracle = _oracle(sched.schedule, x0)
    g = torch.Generator().manual_seed(0)
    z = torch.randn(x0.shape, generator=g)
    for t in sched.timesteps:
        z = sched.step(oracle(z, t), t, z, generator=g).prev_sample
    assert torch.allclose(z, x0, atol=1e-4)


@pytest.mark.parametrize("steps", [1, 10, 50])
def test_ddim_deterministic_chain_with_exact_noise_recovers_x0(steps):
    sched = DDIMScheduler(NO_CLIP)
    sched.set_timesteps(steps)
    x0, eps = _x0(0), _x0(1)
    z = sched.add_noise(x0, eps, torch.full((2,), sched.timesteps[0]))
    for t in sched.timesteps:
        z = sched.step(eps, t, z).prev_sample  # eta = 0: the noise stays eps along the path
    assert torch.allclose(z, x0, atol=1e-4)


def test_ddim_with_oracle_from_pure_noise_recovers_x0():
    sched = make_sampler("ddim", SchedulerConfig(), steps=50)
    x0 = _x0(4)
    oracle = _oracle(sched.schedule, x0)
    z = torch.randn(x0.shape, generator=torch.Generator().manual_seed(0))
    for t in sched.timesteps:
        z = sched.step(oracle(z, t), t, z).prev_sample
    assert torch.allclose(z, x0, atol=1e-4)


def test_timestep_spacing():
    assert leading_timesteps(1000, 50)[:2] == [980, 960] and leading_timesteps(1000, 50)[-1] == 0
    assert len(make_sampler("ddim", SchedulerConfig()).timesteps) == 50
    assert len(make_sampler("ddpm", SchedulerConfig()).timesteps) == 1000
    with pytest.raises(ValueError):
        leading_timesteps(1000, 0)
    with pytest.raises(ValueError):
        make_sampler("euler", SchedulerConfig())  # type: ignore[arg-type]


def test_strided_ddpm_with_oracle_recovers_x0():
    sched = make_sampler("ddpm", SchedulerConfig(), steps=100)
    x0 = _x0(5)
    oracle = _oracle(sched.schedule, x0)
    g = torch.Generator().manual_seed(0)
    z = torch.randn(x0.shape, generator=g)
    for t in sched.timesteps:
        z = sched.step(oracle(z, t), t, z, generator=g).prev_sample
    assert torch.allclose(z, x0, atol=1e-4)


@pytest.mark.parametrize("name,eta", [("ddpm", 0.0), ("ddim", 1.0)])
def test_stochastic_samplers_are_seeded(name, eta):
    cfg = SchedulerConfig()
    eps = _x0(1)

    def run(seed):
        sched = make_sampler(name, cfg, steps=20, eta=eta)
        g = torch.Generator().manual_seed(seed)
        z = torch.randn(eps.shape, generator=g)
        for t in sched.timesteps:
            z = sched.step(eps * 0.1, t, z, generator=g).prev_sample
        return z

    assert torch.equal(run(0), run(0))
    assert not torch.allclose(run(0), run(1))


def test_clipping_keeps_predicted_x0_in_range():
    sched = DDIMScheduler(SchedulerConfig(clip_sample=True))
    z = torch.full((1, 4, 1), 3.0)
    out = sched.step(torch.full_like(z, -5.0), 500, z)
    assert float(out.pred_original_sample.abs().max()) <= 1.0
    assert math.isfinite(float(out.prev_sample.abs().max()))
