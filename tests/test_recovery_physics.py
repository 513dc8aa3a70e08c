"""The physics terms of the recovery energy, the contact-only path, and candidate ranking."""

from __future__ import annotations

import pytest
import torch
import trimesh

from cmt_core.maps import ObjectMaps
from cmt_core.metrics import evaluate_grasps
from cmt_core.objects.cloud import ObjectCloud
from cmt_core.recovery import RecoveryConfig
from cmt_core.recovery.config import EnergyWeights
from cmt_core.recovery.energy import RecoveryEnergy
from cmt_core.recovery.from_maps import build_targets
from cmt_core.recovery.recover import INIT_KINDS, GraspRecovery
from cmt_core.recovery.score import candidate_features, selection_score, wrench_hull_distance
from cmt_core.recovery.targets import RecoveryTargets
from cmt_core.testing import load_registered_hand
from test_recovery import can, known_grasp

HANDS = ("shadowhand", "inspire", "mano")


def known(name):
    """The known constructive grasp of ``name`` on the can: (hand, pose, maps)."""
    pose, _, maps = known_grasp(name)
    return load_registered_hand(name), pose, maps


def only(**weights) -> EnergyWeights:
    """Weights with every term off except those given."""
    zero = {k: 0.0 for k in EnergyWeights.__dataclass_fields__}
    zero["hand"] = 1.0
    return EnergyWeights(**{**zero, **weights})


def descend(hand, energy: RecoveryEnergy, pose: torch.Tensor, steps: int = 60, lr: float = 2e-3) -> torch.Tensor:
    """Plain Adam on the energy from ``pose`` (the recovery loop without restarts)."""
    x = pose.clone().requires_grad_(True)
    opt = torch.optim.Adam([x], lr=lr)
    for step in range(steps):
        opt.zero_grad()
        terms, _ = energy(x, refresh=step % 10 == 0)
        terms.total.sum().backward()
        opt.step()
    return x.detach()


def targets_of(cloud, contact) -> RecoveryTargets:
    return RecoveryTargets(cloud.points[None], cloud.normals[None], contact[None] if contact.ndim == 1 else contact)


@pytest.mark.parametrize("name", HANDS)
def test_object_penetration_term_pushes_the_object_out_of_the_hand(name):
    """A small ball inside the palm: E_open alone moves the hand until the ball is (nearly) out."""
    hand = load_registered_hand(name)
    with torch.no_grad():
        open_pose = hand.make_pose(batch_size=1)
        state = hand.forward(open_pose)
    # a 1 cm ball centred 4 mm inside the palm surface, along the palm normal
    centre = torch.tensor(hand.palm.centre, dtype=hand.dtype) - 0.004 * torch.tensor(hand.palm.normal, dtype=hand.dtype)
    ball = trimesh.creation.icosphere(subdivisions=3, radius=0.01)
    ball.apply_translation(centre.numpy())
    cloud = ObjectCloud.from_mesh(ball, 512, seed=0)
    sdf = cloud.sdf("grid", resolution=48)
    depth = lambda p: float(evaluate_grasps(hand, hand.forward(p), cloud.points, sdf).penetration_mm)
    before = depth(open_pose)
    assert before > 2.0, f"the ball starts {before:.2f} mm inside the hand"
    t = targets_of(cloud, torch.zeros(cloud.num_points, dtype=hand.dtype))
    index = torch.arange(cloud.num_points)[None]
    energy = RecoveryEnergy(hand, t, sdf, only(object_penetration=1.0), index)
    after = depth(descend(hand, energy, open_pose))
    assert after < 0.5 * before, f"object-in-hand depth {before:.2f} -> {after:.2f} mm"
    off = RecoveryEnergy(hand, t, sdf, only(penetration=1.0), index)
    terms, _ = off(open_pose)
    assert float(terms.object_penetration) == 0.0 and off.object_in_hand is None


@pytest.mark.parametrize("name", HANDS)
def test_object_in_hand_candidates_follow_a_hand_that_moves_between_refreshes(name):
    """Active pairs chosen at one pose go stale when the hand moves on; with candidate pairs
    they are re-chosen at the new pose, as a full search there would choose them."""
    from cmt_core.synthesis.self_collision import ObjectInHand

    hand = load_registered_hand(name)
    normal = torch.tensor(hand.palm.normal, dtype=hand.dtype)
    centre = torch.tensor(hand.palm.centre, dtype=hand.dtype) + 0.012 * normal  # 12 mm off the palm
    ball = trimesh.creation.icosphere(subdivisions=3, radius=0.01)
    ball.apply_translation(centre.numpy())
    points = torch.as_tensor(ball.vertices, dtype=hand.dtype)
    with torch.no_grad():
        start = hand.make_pose(batch_size=1)
        moved = start.clone()
        moved[:, :3] += 0.008 * normal  # the palm now 6 mm inside the ball
        a, b = hand.forward(start), hand.forward(moved)
    everything = points.shape[0] * len(hand.primitive_links)
    stale, following, fresh = (ObjectInHand(hand, points, active=16, candidates=c) for c in (0, everything, 0))
    for term in (stale, following):
        term.refresh(a)
    following.refresh_active(b)
    fresh.refresh(b)
    e_stale, e_following, e_fresh = (float(t(b)) for t in (stale, following, fresh))
    assert e_fresh > 0.0
    assert e_following == pytest.approx(e_fresh, rel=1e-6)
    assert e_following >= e_stale - 1e-9


@pytest.mark.parametrize("name", HANDS)
def test_closure_term_brings_parts_beside_the_object_to_it(name):
    """The known grasp backed 15 mm off the can along its palm normal, with an empty contact
    map: E_close alone (with E_pen) brings parts back within the squeeze's reach."""
    hand, pose, _ = known(name)
    cloud, sdf = can()
    t, r, q = hand.split_pose(pose)
    normal = r @ torch.tensor(hand.palm.normal, dtype=hand.dtype)
    away = hand.make_pose(t - 0.015 * normal, r, q)
    t_no_contact = targets_of(cloud, torch.zeros(cloud.num_points, dtype=hand.dtype))
    index = torch.arange(cloud.num_points)[None]

    def near_parts(p):
        return int(candidate_features(hand, p, cloud.points, cloud.normals, sdf).near_parts[0])

    energy = RecoveryEnergy(hand, t_no_contact, sdf, only(closure=1.0, penetration=3.0), index)
    terms, _ = energy(away)
    assert float(terms.closure) > 0
    moved = descend(hand, energy, away, steps=60)
    assert near_parts(moved) >= near_parts(away) + 2, (near_parts(away), near_parts(moved))
    terms_after, _ = energy(moved)
    assert float(terms_after.closure) < 0.75 * float(terms.closure)


@pytest.mark.parametrize("name", HANDS)
def test_self_penetration_term_opens_a_hand_closed_into_itself(name):
    """Joints at their upper limits (fingers folded into the palm): E_spen alone lowers it."""
    from cmt_core.synthesis.self_collision import self_collision_for

    hand = load_registered_hand(name)
    sc = self_collision_for(hand)
    if sc is None:
        pytest.skip(f"{name} has no collision primitives")
    lo, hi = hand.joint_limits
    folded = hand.make_pose(joints=hi[None].clone(), batch_size=1)
    with torch.no_grad():
        before = float(sc.max_depth(hand.forward(folded)))
    if before < 1e-3:
        pytest.skip(f"{name} at its joint limits does not penetrate itself ({before * 1000:.2f} mm)")
    cloud, sdf = can()
    far = trimesh.creation.icosphere(radius=0.01)
    far.apply_translation([1.0, 1.0, 1.0])
    fcloud = ObjectCloud.from_mesh(far, 256, seed=0)
    t = targets_of(fcloud, torch.zeros(fcloud.num_points, dtype=hand.dtype))
    energy = RecoveryEnergy(hand, t, fcloud.sdf("grid", resolution=32), only(self_penetration=1.0, joint_limits=1.0),
                            torch.arange(fcloud.num_points)[None])
    after_pose = descend(hand, energy, folded, steps=60, lr=1e-2)
    with torch.no_grad():
        after = float(sc.max_depth(hand.forward(after_pose)))
    assert after < 0.7 * before, f"self-penetration {before * 1000:.2f} -> {after * 1000:.2f} mm"


def test_contact_only_path_runs_when_fewer_than_three_parts_validate():
    hand, pose, maps = known("shadowhand")
    cloud, sdf = can()
    # every contact point labelled one part: the filter can validate one centre at most
    part = torch.where(maps.contact > 0.5, torch.full_like(maps.part, 15), maps.part)
    one_part = ObjectMaps(maps.contact, part, maps.direction)
    targets, fres = build_targets(hand, cloud.points, cloud.normals, one_part)
    assert int(fres.part_valid.sum()) < 3
    cfg = RecoveryConfig(steps=20, restarts=4)
    result = GraspRecovery(hand, cfg).recover(targets, sdf)
    assert bool(result.contact_only[0])
    assert set(result.init_kinds()) <= {"contact"}
    assert (result.candidate_init == INIT_KINDS.index("contact")).all()
    # with the exact maps, enough parts validate and half the starts fit the part centres
    targets, fres = build_targets(hand, cloud.points, cloud.normals, maps)
    assert int(fres.part_valid.sum()) >= 3
    result = GraspRecovery(hand, cfg).recover(targets, sdf)
    assert not bool(result.contact_only[0])
    assert (result.candidate_init == INIT_KINDS.index("part_centres")).sum() == 2
    # the paper's recovery has no contact-only path
    paper = RecoveryConfig.preset("paper", steps=5, restarts=2)
    targets, _ = build_targets(hand, cloud.points, cloud.normals, one_part)
    assert not bool(GraspRecovery(hand, paper).recover(targets, sdf).contact_only[0])


def test_presets_and_their_checks():
    paper = RecoveryConfig.preset("paper")
    assert paper.weights.object_penetration == paper.weights.self_penetration == paper.weights.closure == 0
    assert (paper.weights.contact, paper.weights.direction, paper.weights.penetration) == (0.1, 0.01, 3.0)
    physics = RecoveryConfig.preset("physics", restarts=3)
    assert physics.restarts == 3 and physics.weights.closure > 0 and physics.weights.object_penetration > 0
    for bad in (dict(restarts=0), dict(steps=-1), dict(closure_parts="some"), dict(energy="magic"),
                dict(pair_candidates=-1)):
        with pytest.raises(ValueError):
            RecoveryConfig(**bad)
    with pytest.raises(ValueError, match="unknown recovery energy"):
        RecoveryConfig.preset("nope")


def test_wrench_hull_distance():
    e = torch.eye(6)
    opposed = torch.cat([e, -e])[None]  # ± every axis: the origin is inside
    assert float(wrench_hull_distance(opposed, torch.ones(1, 12, dtype=torch.bool))) < 1e-3
    one_side = torch.cat([e[:1], e[:1] + 0.1 * e[1:2]])[None]
    d = float(wrench_hull_distance(one_side, torch.ones(1, 2, dtype=torch.bool)))
    assert 0.99 < d <= 1.0 + 1e-6
    none = wrench_hull_distance(opposed, torch.zeros(1, 12, dtype=torch.bool))
    assert float(none) == 2.0


def test_selection_prefers_candidates_within_the_penetration_gate():
    from cmt_core.recovery.score import CandidateFeatures

    f = CandidateFeatures(penetration_mm=torch.tensor([6.0, 1.0, 0.5]), contact_parts=torch.tensor([5, 3, 3]),
                          near_parts=torch.tensor([8, 6, 6]), closure=torch.tensor([0.0, 0.0, 0.0]))
    energy = torch.tensor([1.0, 5.0, 3.0])
    assert int(selection_score(f, energy).argmin()) == 2
    assert int(selection_score(f, energy, rule="energy").argmin()) == 0
    with pytest.raises(ValueError, match="unknown selection rule"):
        selection_score(f, energy, rule="luck")


@pytest.mark.parametrize("name", HANDS)
def test_selection_features_tell_a_pinch_from_a_hand_beside_the_object(name):
    """The features a selection model reads: a thumb-and-finger pinch of a box has its thumb
    on the surface, two or more fingers within reach, touching points and contacts near the
    box; the same hand moved 28 cm off has none of them. The two penetrations are the parts of
    ``penetration_mm``."""
    from cmt_core.recovery.score import GAP_CLIP_MM, REACH
    from cmt_core.testing.pinch import box_mesh, pinch_grasp

    hand = load_registered_hand(name)
    half = 0.0175
    held = pinch_grasp(hand, half).pose
    away = held.clone()
    away[:, :3] += torch.tensor([0.2, 0.2, 0.0], dtype=away.dtype)
    cloud = ObjectCloud.from_mesh(box_mesh(half), 2048)
    f = candidate_features(hand, torch.cat([held, away]), cloud.points, cloud.normals, cloud.sdf("grid"))
    assert float(f.thumb_gap_mm[0]) <= REACH * 1000 and int(f.fingers_near[0]) >= 2
    assert float(f.touching[0]) > 0 and float(f.contact_offset[0]) < 1.5
    assert float(f.thumb_gap_mm[1]) > REACH * 1000 and float(f.palm_gap_mm[1]) <= GAP_CLIP_MM
    assert int(f.fingers_near[1]) == 0 and float(f.touching[1]) == 0 and float(f.contact_offset[1]) == 2.0
    assert torch.allclose(torch.maximum(f.hand_in_object_mm, f.object_in_hand_mm), f.penetration_mm)
    assert set(f.as_dict()) >= {"penetration_mm", "closure", "thumb_gap_mm", "contact_offset"}
