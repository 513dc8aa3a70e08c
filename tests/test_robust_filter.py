"""Robust filter: part centres from ray intersections, outlier points and parts dropped."""

from __future__ import annotations

import math

import pytest
import torch
import trimesh

from cmt_core.maps import compute_maps, part_centroids
from cmt_core.objects import ObjectCloud
from cmt_core.parts import NUM_PARTS
from cmt_core.robust_filter import FilterConfig, robust_filter, solve_part_centres

PARTS = {0: 0.02, 3: 0.009, 6: 0.009, 15: 0.010}  # part id: radius of its (sphere) geometry


def fibonacci_sphere(n: int) -> torch.Tensor:
    i = torch.arange(n, dtype=torch.float64) + 0.5
    phi = torch.arccos(1 - 2 * i / n)
    th = math.pi * (1 + 5**0.5) * i
    return torch.stack([torch.cos(th) * torch.sin(phi), torch.sin(th) * torch.sin(phi), torch.cos(phi)], 1)


@pytest.fixture(scope="module")
def grasp():
    """Exact maps of four parts touching a 4 cm sphere at well separated points."""
    obj = ObjectCloud.from_mesh(trimesh.creation.icosphere(4, 0.04), 1024, seed=0)
    pts, nrm = obj.points.double(), obj.normals.double()
    touch = torch.tensor([[0, 0, 1.0], [1.0, 0, 0], [0, 1.0, 0], [-0.6, -0.6, -0.53]], dtype=torch.float64)
    touch = touch / touch.norm(dim=1, keepdim=True)
    hand, labels = [], []
    for (part, r), t in zip(PARTS.items(), touch):
        n = int(round(4 * math.pi * r * r / 0.003**2))
        hand.append(t * (0.04 + r) + r * fibonacci_sphere(n))
        labels.append(torch.full((n,), part))
    hand, labels = torch.cat(hand), torch.cat(labels)
    true_centres, mask = part_centroids(hand[None], labels)
    maps = compute_maps(pts, nrm, hand[None], labels, true_centres)
    return pts, maps, true_centres[0], mask


def centre_errors(result, true_centres) -> dict[int, float]:
    return {j: float((result.part_centres[0, j] - true_centres[j]).norm()) for j in PARTS}


def test_exact_maps_recover_part_centres(grasp):
    pts, maps, true, mask = grasp
    res = robust_filter(pts, maps.part, maps.direction, maps.contact, part_mask=mask)
    assert res.reliable.shape == (1, len(pts)) and res.part_centres.shape == (1, NUM_PARTS, 3)
    assert res.part_valid[0].tolist() == mask.tolist()
    assert max(centre_errors(res, true).values()) < 0.002
    active = maps.contact[0] >= FilterConfig().min_contact
    assert torch.equal(res.reliable[0], active)  # exact maps: every contact point is reliable
    assert (res.part_centres[0, ~mask] == 0).all()


def test_thirty_percent_random_directions_are_dropped(grasp):
    pts, maps, true, mask = grasp
    gen = torch.Generator().manual_seed(0)
    d = maps.direction.clone()
    noisy = torch.rand(len(pts), generator=gen) < 0.3
    d[0, noisy] = torch.nn.functional.normalize(torch.randn(int(noisy.sum()), 3, generator=gen, dtype=torch.float64), dim=-1)
    res = robust_filter(pts, maps.part, d, maps.contact, part_mask=mask)
    active = maps.contact[0] >= 0.5
    # a random direction passes the 30° ray rule with probability (1 − cos 30°)/2 ≈ 7 %
    assert res.reliable[0][noisy & active].float().mean() < 0.15
    assert res.reliable[0][~noisy & active].float().mean() > 0.95
    assert res.part_valid[0, list(PARTS)].all()
    assert max(centre_errors(res, true).values()) < 0.002  # stated tolerance: 2 mm
    # the paper's two rules alone keep the noisy points and are pulled off by them
    paper = robust_filter(pts, maps.part, d, maps.contact, part_mask=mask,
                          config=FilterConfig(max_angle_deg=180.0, min_inlier_fraction=0.0, hypotheses=0, iterations=1))
    assert paper.reliable[0][noisy & active].all()
    assert max(centre_errors(paper, true).values()) > max(centre_errors(res, true).values())


def test_part_with_noise_only_directions_is_dropped(grasp):
    pts, maps, true, mask = grasp
    gen = torch.Generator().manual_seed(1)
    d = maps.direction.clone()
    sel = maps.part[0] == 3
    d[0, sel] = torch.nn.functional.normalize(torch.randn(int(sel.sum()), 3, generator=gen, dtype=torch.float64), dim=-1)
    res = robust_filter(pts, maps.part, d, maps.contact, part_mask=mask)
    assert not res.part_valid[0, 3] and not res.reliable[0, sel].any()
    assert res.part_valid[0, [0, 6, 15]].all()


def test_far_mislabelled_points_are_dropped_by_tau_b(grasp):
    pts, maps, true, mask = grasp
    parts, d = maps.part.clone(), maps.direction.clone()
    active = maps.contact[0] >= 0.5
    # thumb-distal contact points relabelled as index distal, on the far side of the sphere,
    # with directions aimed exactly at the index-distal centre: only rule (ii) can catch them
    wrong = torch.nonzero(active & (maps.part[0] == 15)).flatten()[:3]
    parts[0, wrong] = 3
    d[0, wrong] = torch.nn.functional.normalize(true[3] - pts[wrong], dim=-1)
    config = FilterConfig(tau_b=0.05)
    assert (pts[wrong] - true[3]).norm(dim=-1).min() > config.tau_b
    res = robust_filter(pts, parts, d, maps.contact, part_mask=mask, config=config)
    assert not res.reliable[0, wrong].any()
    assert res.part_valid[0, 3] and centre_errors(res, true)[3] < 0.002
    loose = robust_filter(pts, parts, d, maps.contact, part_mask=mask, config=FilterConfig(tau_b=1.0))
    assert loose.reliable[0, wrong].all()


def test_low_contact_points_and_absent_parts_are_never_reliable(grasp):
    pts, maps, true, mask = grasp
    res = robust_filter(pts, maps.part, maps.direction, maps.contact)
    assert not res.reliable[0, maps.contact[0] < 0.5].any()
    hand_mask = mask.clone()
    hand_mask[6] = False  # the target hand lacks part 6
    res = robust_filter(pts, maps.part, maps.direction, maps.contact, part_mask=hand_mask)
    assert not res.part_valid[0, 6] and not res.reliable[0, maps.part[0] == 6].any()


def test_part_scores_give_the_same_result_as_ids(grasp):
    pts, maps, _, _ = grasp
    scores = torch.nn.functional.one_hot(maps.part, NUM_PARTS).float() * 3 + 0.1
    a = robust_filter(pts, maps.part, maps.direction, maps.contact)
    b = robust_filter(pts, scores, maps.direction, maps.contact)
    assert torch.equal(a.reliable, b.reliable) and torch.allclose(a.part_centres, b.part_centres)


def test_batch_items_are_independent(grasp):
    pts, maps, _, _ = grasp
    shifted = torch.roll(maps.direction, 1, dims=1)  # scrambled second item
    parts = torch.cat([maps.part, maps.part])
    d = torch.cat([maps.direction, shifted])
    c = torch.cat([maps.contact, maps.contact])
    both = robust_filter(pts, parts, d, c)
    one = robust_filter(pts, maps.part, maps.direction, maps.contact)
    assert torch.equal(both.reliable[0], one.reliable[0])
    assert torch.allclose(both.part_centres[0], one.part_centres[0])


def test_too_few_points_and_parallel_rays_are_invalid_not_nan():
    x = torch.tensor([[[0.0, 0.0, 0.0], [0.01, 0.0, 0.0], [0.02, 0.0, 0.0], [0.0, 0.05, 0.0]]], dtype=torch.float64)
    up = torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64)
    d = up.expand(1, 4, 3).clone()  # parallel rays for part 1; one lone point for part 2
    parts = torch.tensor([[1, 1, 1, 2]])
    res = robust_filter(x, parts, d, torch.ones(1, 4))
    assert not res.part_valid[0, 1] and not res.part_valid[0, 2]
    assert not res.reliable.any() and torch.isfinite(res.part_centres).all()


def test_solve_part_centres_meets_exact_lines():
    centre = torch.tensor([0.01, -0.02, 0.03], dtype=torch.float64)
    x = torch.randn(1, 10, 3, dtype=torch.float64, generator=torch.Generator().manual_seed(0)) * 0.05
    d = centre - x
    w = torch.zeros(1, 10, NUM_PARTS, dtype=torch.float64)
    w[..., 5] = 1.0
    centres, spread, count = solve_part_centres(x, d, w)
    assert torch.allclose(centres[0, 5], centre, atol=1e-10)
    assert spread[0, 5] > 0.05 and count[0, 5] == 10
