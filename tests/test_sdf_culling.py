"""Skipping hand points that stay outside the object: same energy, same recovery, less work."""

from __future__ import annotations

import functools

import pytest
import torch
import trimesh

from cmt_core import build_registry
from cmt_core.maps import maps_from_hand
from cmt_core.objects.cloud import ObjectCloud
from cmt_core.objects.sdf import MeshSDF, PointCloudSDF
from cmt_core.parts import NUM_PARTS
from cmt_core.recovery import GraspRecovery, RecoveryConfig, constructive_grasp
from cmt_core.recovery.from_maps import build_targets
from cmt_core.recovery.init import perturb
from cmt_core.recovery import sdf_culling
from cmt_core.recovery.sdf_culling import CULLED, CulledHandSDF
from cmt_core.recovery.terms import HandDepthTerms
from cmt_core.testing import load_registered_hand

HANDS = build_registry().hand_names()


@functools.lru_cache(maxsize=None)
def can():
    cloud = ObjectCloud.from_mesh(trimesh.creation.cylinder(radius=0.03, height=0.10, sections=48), 1024, seed=0)
    return cloud, cloud.sdf("grid", resolution=48)


def test_grid_lipschitz_bound_holds_and_is_tight():
    _, sdf = can()
    g = torch.Generator().manual_seed(0)
    # pairs inside, near the surface, and across the grid box's faces (it ends 3 cm out)
    p = (torch.rand(20000, 3, generator=g) - 0.5) * torch.tensor([0.2, 0.2, 0.26])
    q = p + torch.randn(20000, 3, generator=g) * 0.004
    ratio = (sdf(p) - sdf(q)).abs() / (p - q).norm(dim=-1)
    assert float(ratio.max()) <= sdf.lipschitz
    assert 1.0 <= sdf.lipschitz < 2.5  # a loose bound would cull nothing


def test_lipschitz_is_claimed_only_where_it_holds():
    assert MeshSDF(trimesh.creation.box((0.05, 0.05, 0.05))).lipschitz is None  # candidate triangles
    cloud, _ = can()
    assert getattr(PointCloudSDF(cloud.points.numpy(), cloud.normals.numpy()), "lipschitz", None) is None


def test_culled_reads_give_the_energy_and_gradient_of_full_reads():
    """Poses drifting onto the object: E_pen, E_dis and their gradients match every step."""
    hand = load_registered_hand("shadowhand")
    cloud, sdf = can()
    pose = constructive_grasp(hand, sdf, cloud.points, torch.tensor([[1.0, 0.0, 0.0]]))
    g = torch.Generator().manual_seed(3)
    start = perturb(pose.repeat(8, 1), hand, 0.3, 0.02, g)
    active = torch.zeros(8, NUM_PARTS)
    active[:, hand.fingertip_parts[:2]] = 1.0
    culled = CulledHandSDF(sdf, hand.surface_parts, active > 0)
    kept = []
    for t in torch.linspace(0, 1, 12):
        poses = ((1 - t) * start + t * pose).requires_grad_(True)  # moves several mm a step
        points = hand.forward(poses).surface_points
        a = HandDepthTerms.apply(sdf(points), hand.surface_parts, active, 0.005, 100.0, NUM_PARTS)
        (ga,) = torch.autograd.grad(sum(x.sum() for x in a), poses, retain_graph=True)
        values = culled(points)
        b = HandDepthTerms.apply(values, hand.surface_parts, active, 0.005, 100.0, NUM_PARTS)
        (gb,) = torch.autograd.grad(sum(x.sum() for x in b), poses)
        kept.append(culled.last_kept_fraction)
        for x, y in zip(a, b):
            assert torch.equal(x, y)
        assert torch.equal(ga, gb)
        skipped = values == CULLED
        full = sdf(points)
        assert (full[skipped] > 0).all(), "a skipped point is inside the object"
        # a pulled part's closest point is never skipped
        parts = hand.surface_parts[None].expand(8, -1)
        for j in hand.fingertip_parts[:2].tolist():
            on = parts == j
            closest = torch.where(on, full, float("inf")).argmin(-1)
            assert not skipped.gather(1, closest[:, None]).any()
    assert kept[0] == 1.0 and min(kept[1:]) < 0.5, f"share of points looked up: {kept}"


def test_small_calls_read_every_point():
    hand = load_registered_hand("shadowhand")
    _, sdf = can()
    culled = CulledHandSDF(sdf, hand.surface_parts, torch.zeros(1, NUM_PARTS, dtype=torch.bool))
    points = hand.forward(hand.make_pose(batch_size=1)).surface_points
    assert points[..., 0].numel() < sdf_culling.MIN_POINTS
    for _ in range(2):
        assert torch.equal(culled(points), sdf(points))
        assert culled.last_kept_fraction == 1.0


def test_without_a_bound_every_point_is_read():
    hand = load_registered_hand("shadowhand")
    cloud, _ = can()
    sdf = PointCloudSDF(cloud.points.numpy(), cloud.normals.numpy())
    culled = CulledHandSDF(sdf, hand.surface_parts, torch.ones(16, NUM_PARTS, dtype=torch.bool))
    points = hand.forward(hand.make_pose(batch_size=16)).surface_points
    assert points[..., 0].numel() >= sdf_culling.MIN_POINTS
    for _ in range(2):
        assert torch.equal(culled(points), sdf(points))
        assert culled.last_kept_fraction == 1.0


@pytest.mark.parametrize("name", HANDS)
def test_recovery_ends_in_the_same_poses_with_culling(name, monkeypatch):
    monkeypatch.setattr(sdf_culling, "MIN_POINTS", 0)  # cull this small batch too
    kept = []
    call = sdf_culling.CulledHandSDF.__call__

    def spy(self, points):
        out = call(self, points)
        kept.append(self.last_kept_fraction)
        return out

    monkeypatch.setattr(sdf_culling.CulledHandSDF, "__call__", spy)
    hand = load_registered_hand(name)
    cloud, sdf = can()
    pose = constructive_grasp(hand, sdf, cloud.points, torch.tensor([[1.0, 0.0, 0.0]]))
    with torch.no_grad():
        maps = maps_from_hand(hand, hand.forward(pose), cloud.points, cloud.normals)
    targets, _ = build_targets(hand, cloud.points, cloud.normals, maps.contact, maps.part, maps.direction)
    results = [
        GraspRecovery(hand, RecoveryConfig(steps=40, restarts=4, cull_sdf=cull)).recover(targets, sdf)
        for cull in (False, True)
    ]
    assert torch.equal(results[0].poses, results[1].poses)
    assert torch.equal(results[0].all_energy, results[1].all_energy)
    assert torch.equal(results[0].history, results[1].history)
    assert min(kept) < 0.5, "the culled run skipped points"
