"""Clustered nearest-hand-point search: the exhaustive search's answer, for every hand."""

from __future__ import annotations

import functools

import pytest
import torch
import trimesh

from cmt_core import build_registry
from cmt_core.maps.clustered_search import FAR_CUTOFF, ClusteredNearest, clustered_search_for
from cmt_core.maps.contact import aligned_distance, nearest_hand_point
from cmt_core.objects.cloud import ObjectCloud
from cmt_core.recovery import constructive_grasp
from cmt_core.recovery.init import perturb
from cmt_core.testing import load_registered_hand

HANDS = build_registry().hand_names()


@functools.lru_cache(maxsize=None)
def can():
    cloud = ObjectCloud.from_mesh(trimesh.creation.cylinder(radius=0.03, height=0.10, sections=48), 512, seed=0)
    return cloud, cloud.sdf("grid", resolution=48)


def poses_around_a_grasp(hand, count: int) -> torch.Tensor:
    """A constructive grasp and ``count - 1`` perturbations of it (rotations up to ~0.3 rad)."""
    cloud, sdf = can()
    pose = constructive_grasp(hand, sdf, cloud.points, torch.tensor([[1.0, 0.0, 0.0]]))
    noisy = perturb(pose.repeat(count - 1, 1), hand, 0.2, 0.01, torch.Generator().manual_seed(0))
    return torch.cat([pose, noisy])


@pytest.mark.parametrize("name", HANDS)
def test_clustered_search_finds_the_exhaustive_nearest_point(name):
    hand = load_registered_hand(name)
    cloud, _ = can()
    poses = poses_around_a_grasp(hand, 8)
    with torch.no_grad():
        h = hand.forward(poses).surface_points
    o = cloud.points[None].expand(8, -1, -1)
    n = cloud.normals[None].expand(8, -1, -1)
    search = clustered_search_for(hand)
    assert search.num_clusters < hand.num_surface_points // 8, "clusters group many points"
    got = search(o, n, h)
    ref = nearest_hand_point(o, n, h)
    d_got, _ = aligned_distance(o, n, h, nearest=got)
    d_ref, _ = aligned_distance(o, n, h, nearest=ref)
    near = d_ref < FAR_CUTOFF
    assert near.sum() > 100, "the grasp puts many object points near the hand"
    # exact where it matters (ties aside, the same point), and never a smaller distance
    assert torch.allclose(d_got[near], d_ref[near], atol=1e-6)
    assert (d_got >= d_ref - 1e-6).all()
    # far points may take another far hand point, but stay beyond the cutoff
    assert (d_got[~near] > FAR_CUTOFF).all()


def test_clusters_stay_within_one_label_and_cover_every_point():
    torch.manual_seed(0)
    pts = torch.rand(300, 3)
    labels = torch.randint(0, 5, (300,))
    search = ClusteredNearest(pts, labels, cluster_size=16)
    members = search.members
    assert members.shape[1] <= 16
    assert set(members.flatten().tolist()) == set(range(300))
    for row in members:
        assert labels[row].unique().numel() == 1


def test_clustered_search_checks_its_input():
    search = ClusteredNearest(torch.rand(64, 3))
    with pytest.raises(ValueError, match="64 hand points"):
        search(torch.rand(1, 10, 3), torch.rand(1, 10, 3), torch.rand(1, 63, 3))
    with pytest.raises(ValueError, match=r"\(P, 3\)"):
        ClusteredNearest(torch.rand(0, 3))
