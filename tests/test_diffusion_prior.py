"""The correspondence prior: the normalised frame and the carried maps."""

from __future__ import annotations

import torch
import torch.nn.functional as F

from cmt_core.diffusion.prior import carry_maps, correspondence, normalise_cloud, prior_channels, prior_width
from cmt_core.parts import NUM_PARTS


def _cloud(n=200, seed=0):
    g = torch.Generator().manual_seed(seed)
    return (torch.rand(1, n, 3, generator=g) - 0.5) * torch.tensor([0.08, 0.05, 0.12])


def test_normalised_frame_is_centred_with_unit_half_extent():
    pts = _cloud() * 3 + torch.tensor([0.4, -0.2, 0.1])
    z = normalise_cloud(pts)
    assert torch.allclose(z.amin(1), -torch.ones(3), atol=1e-6) and torch.allclose(z.amax(1), torch.ones(3), atol=1e-6)


def test_a_stretched_and_moved_copy_corresponds_point_to_point():
    """A target that is the template stretched per axis and moved lands on the template in
    the normalised frame, so each point finds itself (the metric frame does not)."""
    tp = _cloud()
    perm = torch.randperm(tp.shape[1], generator=torch.Generator().manual_seed(1))
    ap = tp[:, perm] * torch.tensor([1.5, 0.7, 1.2]) + torch.tensor([0.01, 0.0, -0.02])
    idx, w, nearest = correspondence(tp, ap, k=1)
    assert torch.equal(idx[0, :, 0], perm) and float(nearest.max()) < 2e-3 and torch.allclose(w, torch.ones_like(w))
    idx_m, _, _ = correspondence(tp, ap, k=1, normalise=False)
    assert (idx_m[0, :, 0] != perm).float().mean() > 0.5


def test_carried_maps_are_valid_maps():
    tp, ap = _cloud(seed=0), _cloud(150, seed=1)
    g = torch.Generator().manual_seed(2)
    maps = {"contact": torch.rand(1, 200, generator=g), "part": torch.randint(0, NUM_PARTS, (1, 200), generator=g),
            "direction": F.normalize(torch.randn(1, 200, 3, generator=g), dim=-1)}
    idx, w, _ = correspondence(tp, ap, k=3)
    assert torch.allclose(w.sum(-1), torch.ones(1, 150))
    out = carry_maps(maps, idx, w)
    assert out["contact"].shape == (1, 150, 1) and 0 <= float(out["contact"].min()) and float(out["contact"].max()) <= 1
    assert torch.allclose(out["part"].sum(-1), torch.ones(1, 150), atol=1e-6)
    assert torch.allclose(out["direction"].norm(dim=-1), torch.ones(1, 150), atol=1e-5)
    ch = prior_channels(tp, maps, ap.expand(2, -1, -1), ("contact", "part"))
    assert ch.shape == (2, 150, prior_width(("contact", "part"))) == (2, 150, 1 + NUM_PARTS + 1)
