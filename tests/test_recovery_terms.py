"""The closed-form energy terms: float64 gradchecks, and values and gradients equal to the
plain autograd expressions of the same formulas (cmt_core.recovery.energy's docstring)."""

from __future__ import annotations

import pytest
import torch

from cmt_core.maps.contact import CONTACT_GAMMA, CONTACT_SIGMA, aligned_distance, contact_from_distance
from cmt_core.recovery.terms import ContactTerm, DirectionTerm, HandDepthTerms

B, N, P, J = 3, 40, 60, 16


def _unit(x: torch.Tensor) -> torch.Tensor:
    return x / x.norm(dim=-1, keepdim=True)


def contact_inputs(dtype=torch.float64):
    g = torch.Generator().manual_seed(0)
    points = torch.rand(B, N, 3, generator=g, dtype=dtype) * 0.05
    normals = _unit(torch.randn(B, N, 3, generator=g, dtype=dtype))
    # hand points 0-3 cm from the object points: contact values across the whole (0, 1)
    hand = points + torch.randn(B, N, 3, generator=g, dtype=dtype) * 0.012
    target = torch.rand(B, N, generator=g, dtype=dtype)
    return hand, points, normals, target


def test_contact_term_matches_the_autograd_expression():
    hand, points, normals, target = contact_inputs()
    h1 = hand.clone().requires_grad_(True)
    ours = ContactTerm.apply(h1, points, normals, target, CONTACT_GAMMA, CONTACT_SIGMA)
    (ours * torch.arange(1.0, B + 1, dtype=ours.dtype)).sum().backward()
    h2 = hand.clone().requires_grad_(True)
    nearest = torch.arange(N).expand(B, N)
    dist, _ = aligned_distance(points, normals, h2, nearest=nearest)
    ref = ((target - contact_from_distance(dist)) ** 2).sum(-1)
    (ref * torch.arange(1.0, B + 1, dtype=ref.dtype)).sum().backward()
    assert torch.allclose(ours, ref, rtol=1e-10, atol=1e-12)
    assert h2.grad.abs().max() > 1.0, "the inputs exercise the gradient"
    assert torch.allclose(h1.grad, h2.grad, rtol=1e-8, atol=1e-10)


def test_contact_term_gradcheck():
    hand, points, normals, target = contact_inputs()
    hand.requires_grad_(True)
    assert torch.autograd.gradcheck(
        lambda h: ContactTerm.apply(h, points, normals, target, CONTACT_GAMMA, CONTACT_SIGMA), (hand,), eps=1e-7, atol=1e-5
    )


def direction_inputs(dtype=torch.float64):
    g = torch.Generator().manual_seed(1)
    points = torch.rand(B, N, 3, generator=g, dtype=dtype) * 0.05
    centres = points + torch.randn(B, N, 3, generator=g, dtype=dtype) * 0.03
    direction = _unit(torch.randn(B, N, 3, generator=g, dtype=dtype))
    weight = torch.rand(B, N, generator=g, dtype=dtype) * (torch.rand(B, N, generator=g, dtype=dtype) > 0.3)
    return centres, points, direction, weight


def test_direction_term_matches_the_autograd_expression():
    centres, points, direction, weight = direction_inputs()
    c1 = centres.clone().requires_grad_(True)
    ours = DirectionTerm.apply(c1, points, direction, weight)
    ours.sum().backward()
    c2 = centres.clone().requires_grad_(True)
    cos = (torch.nn.functional.normalize(c2 - points, dim=-1) * direction).sum(-1)
    ref = (weight * (1 - cos)).sum(-1)
    ref.sum().backward()
    assert torch.allclose(ours, ref, rtol=1e-10, atol=1e-12)
    assert torch.allclose(c1.grad, c2.grad, rtol=1e-8, atol=1e-10)


def test_direction_term_gradcheck():
    centres, points, direction, weight = direction_inputs()
    centres.requires_grad_(True)
    assert torch.autograd.gradcheck(lambda c: DirectionTerm.apply(c, points, direction, weight), (centres,), eps=1e-7, atol=1e-5)


def depth_inputs(dtype=torch.float64):
    g = torch.Generator().manual_seed(2)
    sd = (torch.rand(B, P, generator=g, dtype=dtype) - 0.3) * 0.04  # −12 … +28 mm
    parts = torch.randint(0, J - 3, (P,), generator=g)  # the last parts have no points
    active = (torch.rand(B, J, generator=g) > 0.4).to(dtype)
    active[:, -1] = 1.0  # an active part without points: its gap reads 1 m
    return sd, parts, active


@pytest.mark.parametrize("with_tie", [False, True])
def test_depth_terms_match_the_autograd_expression(with_tie):
    sd, parts, active = depth_inputs()
    if with_tie:  # two points of one part share its minimum: autograd splits the gradient
        first = torch.nonzero(parts == parts[0]).flatten()
        sd[:, first[1]] = sd[:, first].min(-1).values
        sd[:, first[0]] = sd[:, first[1]]
    s1 = sd.clone().requires_grad_(True)
    pen, dis = HandDepthTerms.apply(s1, parts, active, 0.005, 100.0, J)
    (pen + 2 * dis).sum().backward()
    s2 = sd.clone().requires_grad_(True)
    ref_pen = torch.relu(-s2).sum(-1) * 100.0
    gap = s2.new_full((B, J), 1.0).scatter_reduce(1, parts[None].expand(B, -1), s2, "amin", include_self=True)
    ref_dis = (torch.relu(gap - 0.005) * active).sum(-1) * 100.0
    (ref_pen + 2 * ref_dis).sum().backward()
    assert torch.allclose(pen, ref_pen) and torch.allclose(dis, ref_dis)
    assert (dis > 0).any() and (pen > 0).any(), "both terms are exercised"
    assert torch.allclose(s1.grad, s2.grad)


def test_depth_terms_gradcheck():
    sd, parts, active = depth_inputs()
    sd.requires_grad_(True)
    assert torch.autograd.gradcheck(
        lambda s: HandDepthTerms.apply(s, parts, active, 0.005, 100.0, J), (sd,), eps=1e-8, atol=1e-5
    )
