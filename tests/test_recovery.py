"""Grasp recovery: round trips per hand and transfers across hands (DESIGN.md §6)."""

from __future__ import annotations

import functools
import warnings

import pytest
import torch
import trimesh

from cmt_core import build_registry
from cmt_core.maps import maps_from_hand
from cmt_core.metrics import evaluate_grasps
from cmt_core.objects.cloud import ObjectCloud
from cmt_core.recovery import RecoveryConfig, constructive_grasp, remap_parts
from cmt_core.recovery.from_maps import build_targets, recover_from_maps
from cmt_core.recovery.init import palm_aligned_pose, perturb
from cmt_core.recovery.targets import part_fallback_table
from cmt_core.testing import load_registered_hand
from cmt_core.parts import PART_IDS

HANDS = build_registry().hand_names()
#: the paper's energy: its minimum is the grasp whose maps it is given (the round trips below)
CONFIG = RecoveryConfig.preset("paper", steps=200, restarts=4, seed=0, select_object_penetration=True)
#: the default physics energy
PHYSICS = RecoveryConfig.preset("physics", steps=200, restarts=4, seed=0)


@functools.lru_cache(maxsize=None)
def can():
    """A 6 cm wide, 10 cm tall cylinder (a soup can), 1024 points."""
    cloud = ObjectCloud.from_mesh(trimesh.creation.cylinder(radius=0.03, height=0.10, sections=48), 1024, seed=0)
    return cloud, cloud.sdf("grid", resolution=64)


@functools.lru_cache(maxsize=None)
def known_grasp(name):
    hand = load_registered_hand(name)
    cloud, sdf = can()
    pose = constructive_grasp(hand, sdf, cloud.points, torch.tensor([[1.0, 0.0, 0.0]]))
    with torch.no_grad():
        state = hand.forward(pose)
        maps = maps_from_hand(hand, state, cloud.points, cloud.normals)
    return pose, state, maps


def touching_tips(hand, maps, state) -> torch.Tensor:
    """(F,) bool: fingertips whose part the maps put in contact (≥ 3 points with c > 0.5)."""
    parts = maps.part[0][maps.contact[0] > 0.5]
    counts = torch.bincount(parts, minlength=16)
    return counts[hand.fingertip_parts] >= 3


def test_part_fallbacks():
    mask = torch.zeros(16, dtype=torch.bool)
    mask[[0, PART_IDS["index_proximal"], PART_IDS["index_distal"], PART_IDS["thumb_distal"]]] = True
    table = part_fallback_table(mask)
    assert table[PART_IDS["index_middle"]] in (PART_IDS["index_proximal"], PART_IDS["index_distal"])
    assert table[PART_IDS["thumb_proximal"]] == PART_IDS["thumb_distal"]
    assert table[PART_IDS["little_distal"]] == -1
    labels = torch.tensor([[0, 2, 9, 15]])
    assert remap_parts(labels, mask).tolist() == [[0, int(table[2]), -1, 15]]


@pytest.mark.parametrize("name", HANDS)
def test_constructive_grasp_touches_without_penetrating(name):
    hand = load_registered_hand(name)
    cloud, sdf = can()
    _, state, maps = known_grasp(name)
    m = evaluate_grasps(hand, state, cloud.points, sdf)
    assert float(m.max_penetration_mm) < 3.0
    assert int((maps.contact > 0.5).sum()) >= 5, "the grasp touches the object"
    assert int(touching_tips(hand, maps, state).sum()) >= 2, "at least two fingers touch"


def test_flat_joints_lower_the_fingertips_onto_the_palm_plane_and_leave_the_hand_alone():
    from cmt_core.recovery.constructive import flat_joints

    hand = load_registered_hand(HANDS[0])
    before = set(vars(hand))
    flat = flat_joints(hand)
    assert flat.shape == (hand.num_joints,)
    lo, hi = hand.joint_limits
    assert bool(((flat >= lo - 1e-6) & (flat <= hi + 1e-6)).all())
    c, n, _ = hand.palm_vectors()

    def height(joints):
        with torch.no_grad():
            tips = hand.forward(hand.make_pose(joints=joints[None])).fingertips[0]
        return float((((tips - c) @ n) ** 2).sum())

    assert height(flat) < height(hand.open_joints)
    assert flat_joints(hand) is flat, "found once per hand"
    assert set(vars(hand)) == before, "nothing is written onto the hand"


def round_trip(name: str, config: RecoveryConfig):
    """maps of the known grasp of ``name`` recovered from a perturbed start: (result, the
    known state, its maps, the recovered state, its maps, metrics against the known maps)."""
    hand = load_registered_hand(name)
    cloud, sdf = can()
    pose, state, maps = known_grasp(name)
    start = perturb(pose, hand, 0.1, 0.005, torch.Generator().manual_seed(1))
    result = recover_from_maps(
        hand, sdf, cloud.points, cloud.normals, maps.contact, maps.part, maps.direction, config=config, init_poses=start
    )
    with torch.no_grad():
        got_state = hand.forward(result.poses)
        got = maps_from_hand(hand, got_state, cloud.points, cloud.normals)
        metrics = evaluate_grasps(hand, got_state, cloud.points, sdf, contact=got.contact, reference_contact=maps.contact)
    return result, state, maps, got_state, got, metrics


@pytest.mark.parametrize("name", HANDS)
def test_round_trip_from_perturbed_start(name):
    """maps of a known grasp → recovery (the paper's energy) from a perturbed start → the same contact."""
    hand = load_registered_hand(name)
    result, state, maps, got_state, _, metrics = round_trip(name, CONFIG)
    assert float(metrics.contact_error) <= 0.05
    assert float(metrics.max_penetration_mm) <= 2.0
    tips = touching_tips(hand, maps, state)
    moved = (got_state.fingertips[0] - state.fingertips[0]).norm(dim=-1)
    assert (moved[tips] < 0.01).all(), f"touching fingertips moved {moved[tips].tolist()} m"
    assert result.history[-1] < result.history[0], "the energy went down"
    for term in result.terms.values():
        assert torch.isfinite(term).all()


GRIPPER_CLOSURE_GAP = pytest.mark.xfail(
    strict=True,
    reason="the three-finger example gripper's known can grasp touches with 4 parts; recovered with the "
    "physics energy (closure on every part, palm included) from a perturbed start it ends with 2 "
    "(contact error 0.18), while the paper's energy returns to the grasp",
)
PHYSICS_HANDS = [pytest.param(n, marks=GRIPPER_CLOSURE_GAP) if n == "gripper3" else n for n in HANDS]


@pytest.mark.parametrize("name", PHYSICS_HANDS)
def test_physics_round_trip_touches_without_penetrating(name):
    """maps of a known grasp → physics recovery: within the penetration gate both ways, as many
    parts touching as the known grasp (three at most), and the hand touches where the maps say (the closure term makes
    it touch more besides, so the contact error itself is not the measure here)."""
    hand = load_registered_hand(name)
    cloud, sdf = can()
    result, state, maps, _, got, metrics = round_trip(name, PHYSICS)
    assert float(metrics.max_penetration_mm) <= 4.0
    known_parts = int(evaluate_grasps(hand, state, cloud.points, sdf).contact_parts)
    assert int(metrics.contact_parts) >= min(3, known_parts), "at least as many parts touch as in the known grasp (3 at most)"
    wanted = cloud.points[maps.contact[0] > 0.5]
    touched = cloud.points[got.contact[0] > 0.5]
    gap = torch.cdist(wanted, touched).min(-1).values
    assert float((gap < 0.01).float().mean()) > 0.8, "most of the maps' contact lies by a touched point"
    assert result.candidates.shape == (1, PHYSICS.restarts, hand.pose_dim)
    assert result.history[-1] < result.history[0], "the energy went down"


INSPIRE_GAP = pytest.mark.xfail(
    strict=True,
    reason="this ShadowHand power grasp (palm and thumb base round the can) recovered with "
    "Inspire's 6 coupled joints reaches a contact error of 0.22 (target 0.1, seeds 0-7: "
    "0.211-0.223); minimising the contact error itself from 64 starts "
    "(benchmarks/attainable_contact.py) got no lower than 0.169 (MANO: 0.099, recovery 0.098)",
)
ACROSS = [pytest.param(n, marks=INSPIRE_GAP) if n == "inspire" else n for n in ("inspire", "mano") if n in HANDS]


@pytest.mark.parametrize("target", ACROSS)
def test_across_hands(target):
    """ShadowHand maps recovered with another hand: same contact, no penetration, tips touch.

    MANO passes at the default seed 0 (contact error 0.098) with no margin: seeds 1-7 end at
    0.113-0.131, and the lowest error a direct search of the contact error found is 0.099
    (benchmarks/attainable_contact.py), so a change that moves this figure is a change in
    recovery quality worth looking at, not noise to tune away.
    """
    source = load_registered_hand("shadowhand")
    hand = load_registered_hand(target)
    cloud, sdf = can()
    template_pose, _, maps = known_grasp("shadowhand")
    start = palm_aligned_pose(source, template_pose, hand)  # the template's palm, the target's hand
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # parts the target hand lacks are reported, then mapped
        result = recover_from_maps(
            hand, sdf, cloud.points, cloud.normals, maps.contact, maps.part, maps.direction,
            config=RecoveryConfig.preset("paper", restarts=8, select_object_penetration=True), init_poses=start,
        )
    with torch.no_grad():
        st = hand.forward(result.poses)
        got = maps_from_hand(hand, st, cloud.points, cloud.normals)
        metrics = evaluate_grasps(hand, st, cloud.points, sdf, contact=got.contact, reference_contact=maps.contact)
    assert float(metrics.contact_error) <= 0.1
    assert float(metrics.max_penetration_mm) <= 2.0
    # every fingertip whose (remapped) part the maps ask for touches the object: the surface
    # of that distal part comes within 5 mm (a fingertip touches with its pad; the keypoint
    # at the very tip stands 6-10 mm off even in each hand's own constructive grasps)
    wanted = remap_parts(maps.part[0][maps.contact[0] > 0.5], hand.part_mask)
    counts = torch.bincount(wanted[wanted >= 0], minlength=16)
    ask = counts[hand.fingertip_parts] >= 3
    assert ask.any()
    surface_gap = sdf(st.surface_points[0]).abs()
    gaps = torch.stack([surface_gap[hand.surface_parts == p].min() for p in hand.fingertip_parts.tolist()])
    assert (gaps[ask] < 0.005).all(), f"fingertip gaps {gaps[ask].tolist()} m"


def test_contact_only_and_missing_maps_warn():
    hand = load_registered_hand("shadowhand")
    cloud, sdf = can()
    _, _, maps = known_grasp("shadowhand")
    with pytest.warns(UserWarning, match="contact map only"):
        targets, _ = build_targets(hand, cloud.points, cloud.normals, maps.contact, maps.part, None)
    assert targets.part is None and targets.direction is None
    with pytest.raises(ValueError, match="NaN"):
        build_targets(hand, cloud.points, cloud.normals, torch.full_like(maps.contact, float("nan")))


@pytest.mark.parametrize("name", HANDS)
def test_part_centre_fit_bends_the_hand_towards_estimated_centres(name):
    """From the open hand, the fit moves the part centres onto those of a grasp."""
    from cmt_core.recovery.init import fit_part_centres

    hand = load_registered_hand(name)
    pose, state, _ = known_grasp(name)
    start = perturb(hand.make_pose(pose[:, :3], hand.split_pose(pose)[1]), hand, 0.1, 0.005, torch.Generator().manual_seed(2))
    valid = hand.part_mask[None].clone()
    fitted = fit_part_centres(hand, start, state.part_centres, valid, steps=60)
    with torch.no_grad():
        before = (hand.forward(start).part_centres - state.part_centres).norm(dim=-1)[valid].mean()
        after = (hand.forward(fitted).part_centres - state.part_centres).norm(dim=-1)[valid].mean()
    assert after < 0.5 * before, f"mean centre error {float(before) * 1000:.1f} -> {float(after) * 1000:.1f} mm"
    lo, hi = hand.joint_limits
    assert ((fitted[:, 9:] >= lo - 1e-6) & (fitted[:, 9:] <= hi + 1e-6)).all()
    assert torch.equal(fit_part_centres(hand, start, state.part_centres, valid, steps=0), start)


def test_build_targets_takes_object_maps_as_the_loose_maps():
    from cmt_core.maps import ObjectMaps

    hand = load_registered_hand("shadowhand")
    cloud, _ = can()
    _, _, maps = known_grasp("shadowhand")
    whole, fres = build_targets(hand, cloud.points, cloud.normals, maps)
    loose, _ = build_targets(hand, cloud.points, cloud.normals, maps.contact, maps.part, maps.direction)
    assert fres is not None
    for field in ("contact", "part", "direction", "reliable", "part_centres", "part_valid"):
        assert torch.equal(getattr(whole, field), getattr(loose, field)), field
    with pytest.warns(UserWarning, match="contact map only"):
        only, _ = build_targets(hand, cloud.points, cloud.normals, ObjectMaps(maps.contact, maps.part))
    assert only.part is None
    with pytest.raises(TypeError, match="inside the ObjectMaps"):
        build_targets(hand, cloud.points, cloud.normals, maps, maps.part)


@pytest.mark.parametrize("name", HANDS)
def test_split_pose_6d_is_the_raw_pose(name):
    hand = load_registered_hand(name)
    pose = perturb(hand.make_pose(batch_size=3), hand, 0.3, 0.02, torch.Generator().manual_seed(0))
    t, r6, q = hand.split_pose(pose, "6d")
    assert r6.shape == (3, 6) and q.shape == (3, hand.num_joints)
    assert torch.equal(torch.cat([t, r6, q], dim=-1), pose)
    t2, rot, q2 = hand.split_pose(pose)
    assert torch.equal(t2, t) and torch.equal(q2, q) and rot.shape == (3, 3, 3)
    assert torch.allclose(rot @ rot.transpose(1, 2), torch.eye(3, dtype=rot.dtype).expand(3, 3, 3), atol=1e-5)
    with pytest.raises(ValueError, match="rotation must be"):
        hand.split_pose(pose, "quaternion")
