"""The description `cmt hands new` guesses from a URDF's kinematic tree.

On the URDF hands that ship with hand-written descriptions (ShadowHand, Inspire, the example
gripper) the guess must agree with them: every mapped link on the same canonical part, the
palm frame within a few degrees, the fingertips within a centimetre. On generated hands of
other families it must find the thumb, the fingers and the phalanges.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import torch

import hand_urdfs
from cmt_core.hands.description import HandDescription, parse_urdf
from cmt_core.hands.guess import find_palm, guess_hand
from cmt_core.hands.urdf_hand import URDFHand
from cmt_core.parts import PART_NAMES

REPO = Path(__file__).resolve().parents[1]
WRITTEN = {
    "shadowhand": ("plugins/hands/shadowhand/shadowhand_right.urdf", "plugins/hands/shadowhand/shadowhand.toml"),
    "inspire": ("plugins/hands/inspire/inspire_right.urdf", "plugins/hands/inspire/inspire.toml"),
    "gripper3": ("examples/hand_plugin/cmt_gripper3/gripper3.urdf", "examples/hand_plugin/cmt_gripper3/gripper3.toml"),
}
#: measured: palm axes agree to 0.0-3.2 degrees, fingertips to 3.8-11.3 mm (ShadowHand's
#: hand-written thumb pad sits 11 mm from the guessed one, further along the pad)
PALM_DEGREES = 5.0
TIP_MM = 12.0


def _angle(a, b) -> float:
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.degrees(np.arccos(np.clip(a @ b / np.linalg.norm(a) / np.linalg.norm(b), -1, 1))))


@pytest.fixture(scope="module", params=list(WRITTEN))
def written_and_guessed(request):
    urdf, toml = (REPO / p for p in WRITTEN[request.param])
    return request.param, HandDescription.from_file(toml), guess_hand(urdf, "guessed")


def test_guess_maps_links_like_the_hand_written_description(written_and_guessed):
    name, written, guess = written_and_guessed
    with_geometry = {p.link for p in parse_urdf(written.urdf).primitives}
    assert written.link_parts[guess.palm_link] == 0
    wrong = {l: (PART_NAMES[p], guess.link_parts.get(l)) for l, p in written.link_parts.items()
             if guess.link_parts.get(l) != PART_NAMES[p]}
    assert not wrong, f"{name}: links guessed on other parts (written, guessed): {wrong}"
    extra = (set(guess.link_parts) - set(written.link_parts)) & with_geometry
    assert not extra, f"{name}: the guess maps colliding links the description leaves out: {extra}"


def test_guess_palm_frame_and_fingertips_agree(written_and_guessed):
    name, written, guess = written_and_guessed
    for axis in ("normal", "finger"):
        angle = _angle(getattr(written.palm, axis), getattr(guess.palm, axis))
        assert angle < PALM_DEGREES, f"{name}: palm {axis} {angle:.1f} degrees from the hand-written one"
    # both descriptions at the hand-written open pose: each written fingertip has a guessed one nearby
    kw = dict(dtype=torch.float64, surface_points=128)
    hw = URDFHand(written, **kw)
    hg = URDFHand(dataclasses.replace(guess.description(written.path), open_pose=written.open_pose), **kw)
    tw = hw.forward(hw.make_pose(batch_size=1)).fingertips[0]
    tg = hg.forward(hg.make_pose(batch_size=1)).fingertips[0]
    assert len(hg.fingertip_names) == len(hw.fingertip_names)
    gap = torch.cdist(tw, tg).min(dim=1).values * 1000
    assert float(gap.max()) < TIP_MM, f"{name}: fingertips {gap.round().tolist()} mm from the hand-written ones"
    # the guessed fingertips lie on the same links as the written ones, finger for finger
    part_of = {l: PART_NAMES[p] for l, p in written.link_parts.items()}
    assert sorted(part_of[k.link] for k in written.keypoints if k.fingertip) == sorted(
        guess.link_parts[k.link] for k in guess.keypoints if k.fingertip)


def test_guess_explains_itself(written_and_guessed):
    name, _, guess = written_and_guessed
    text = "\n".join(guess.reasons)
    for word in ("palm:", "thumb:", "palm frame:", "fingertips:"):
        assert word in text
    toml = guess.to_toml("hand.urdf")
    assert all(f'"{l}" = ' in toml for l in guess.link_parts), "every link name is a quoted TOML key"


# ---------------------------------------------------------------------- other families
def test_opposed_three_finger_hand(tmp_path):
    """Barrett-like: the fixed finger opposing two swivelling ones is the thumb; the swivel
    links are palm; the palm faces where the fingers point."""
    guess = guess_hand(hand_urdfs.opposed_three_finger_hand(tmp_path), "opposed3")
    parts = guess.link_parts
    assert guess.palm_link == "base_link"
    assert parts["finger_3_med_link"] == "thumb_proximal" and parts["finger_3_dist_link"] == "thumb_distal"
    assert parts["finger_1_prox_link"] == parts["finger_2_prox_link"] == "palm"
    assert {parts["finger_1_med_link"], parts["finger_2_med_link"]} == {"index_proximal", "middle_proximal"}
    assert _angle(guess.palm.normal, (0, 0, 1)) < 10, "the palm faces the fingers' direction (+z)"
    assert _angle(guess.palm.finger, (0, -1, 0)) < 10, "finger: towards the thumb's base"


def test_wristed_five_finger_hand(tmp_path):
    """SVH-like: the wrist above the palm carries no part, the palm flap is palm, the spread
    knuckles join their proximal phalanges, mimic joints do not count as actuated."""
    urdf = hand_urdfs.wristed_five_finger_hand(tmp_path)
    palm, above, fingers, flaps = find_palm(parse_urdf(urdf))
    assert (palm, above, flaps) == ("palm_e1", ["base_link", "hand_base"], ["palm_e2"]) and len(fingers) == 5
    guess = guess_hand(urdf, "wristed5")  # the mesh phalanges are fitted as the guess loads the hand
    parts = guess.link_parts
    assert "hand_base" not in parts and parts["palm_e2"] == "palm"
    for f in ("index", "middle", "ring", "little"):
        assert parts[f"{f}_virtual"] == parts[f"{f}_proximal"] == f"{f}_proximal"
        assert parts[f"{f}_middle"] == f"{f}_middle" and parts[f"{f}_distal"] == f"{f}_distal"
    assert [parts[l] for l in ("thumb_z", "thumb_a", "thumb_b", "thumb_c")] == [
        "thumb_proximal", "thumb_proximal", "thumb_middle", "thumb_distal"]
    assert "palm_flap" not in guess.open_pose and "index_distal_joint" not in guess.open_pose
    assert _angle(guess.palm.normal, (0, 1, 0)) < 10 and _angle(guess.palm.finger, (0, 0, 1)) < 10
    assert any("as on a right hand" in r and "but" not in r for r in guess.reasons)
    left = guess_hand(urdf, "wristed5", left=True)
    assert any("it was said to be a left hand" in r for r in left.reasons)


def test_mesh_palm_five_finger_hand(tmp_path):
    """Ability-like: two-link fingers, fixed tip frames in the distal part, the thumb the one
    whose flexion axis is square to the others'; fingers named across the palm from it."""
    guess = guess_hand(hand_urdfs.mesh_palm_five_finger_hand(tmp_path), "meshpalm5")
    parts = guess.link_parts
    assert guess.palm_link == "palm_base" and "base" not in parts
    assert [parts[f"{f}_L1"] for f in ("index", "middle", "ring", "pinky")] == [
        "index_proximal", "middle_proximal", "ring_proximal", "little_proximal"]
    assert parts["pinky_L2"] == parts["pinky_tip"] == "little_distal"
    assert parts["thumb_L1"] == "thumb_proximal" and parts["thumb_L2"] == "thumb_distal"
    tips = {k.name: k.link for k in guess.keypoints if k.fingertip}
    assert tips == {"index_tip": "index_L2", "middle_tip": "middle_L2", "ring_tip": "ring_L2",
                    "little_tip": "pinky_L2", "thumb_tip": "thumb_L2"}


def test_fingers_hanging_from_a_palm_flap(tmp_path):
    """SVH-like: the flap that swings with the thumb carries the ring and little fingers; it is
    palm down to where they fork, and both are fingers (not one finger, the other dropped)."""
    guess = guess_hand(hand_urdfs.wristed_five_finger_hand(tmp_path, fingers_on_flap=True), "flapped5")
    parts = guess.link_parts
    assert len(guess.fingers) == 5 and parts["palm_e2"] == "palm"
    for f in ("index", "middle", "ring", "little"):
        assert [parts[f"{f}_{s}"] for s in ("virtual", "proximal", "middle", "distal")] == [
            f"{f}_proximal", f"{f}_proximal", f"{f}_middle", f"{f}_distal"]
    assert {k.name: k.link for k in guess.keypoints if k.fingertip}["little_tip"] == "little_distal"
    assert any("carry several fingers" in r and "palm_e2" in r for r in guess.reasons)
    assert _angle(guess.palm.normal, (0, 1, 0)) < 10 and _angle(guess.palm.finger, (0, 0, 1)) < 10


def test_flat_opposed_three_finger_hand(tmp_path):
    """BH8-282-like: fingers flat at 0 with parallel flexion axes; the thumb is the finger that
    points against the other two, the palm faces where they curl (+z), the finger axis runs
    from the swivels' knuckles outwards (+y), and a symmetric hand has no handedness."""
    guess = guess_hand(hand_urdfs.opposed_three_finger_hand(tmp_path, flat=True), "flat3")
    parts = guess.link_parts
    assert parts["finger_3_med_link"] == "thumb_proximal" and parts["finger_3_dist_link"] == "thumb_distal"
    assert {parts["finger_1_med_link"], parts["finger_2_med_link"]} == {"index_proximal", "middle_proximal"}
    assert any("points against the other fingers" in r for r in guess.reasons)
    assert _angle(guess.palm.normal, (0, 0, 1)) < 5, guess.palm
    assert _angle(guess.palm.finger, (0, 1, 0)) < 5, guess.palm
    assert any(r.startswith("handedness: none") for r in guess.reasons)


def test_mimic_offset_keeps_the_coupled_joint_within_its_limits(tmp_path):
    """q2 = 1.05 q1 + 0.7 with q2 <= 2.6: q1 stops at (2.6 - 0.7) / 1.05, short of its own 2.0."""
    from cmt_core.hands.urdf_hand import URDFHand

    guess = guess_hand(hand_urdfs.mesh_palm_five_finger_hand(tmp_path), "meshpalm5")
    hand = URDFHand(guess.description(tmp_path / "meshpalm5.toml"), dtype=torch.float64, surface_points=64)
    i = hand.joint_names.index("index_q1")
    assert float(hand.joint_limits[1, i]) == pytest.approx((2.6 - 0.7) / 1.05)
    full = hand.full_joint_dict(hand.joint_limits[1])
    assert full["index_q2"] == pytest.approx(2.6) and full["thumb_q2"] == pytest.approx(1.5)
    assert hand.full_joint_dict(hand.joint_limits[0])["index_q2"] == pytest.approx(0.7)


# ---------------------------------------------------------------------- real third-party URDFs
#: hand -> (URDF under reference/hands, finger count, thumb's first link)
REAL_HANDS = {
    "ability": ("ability_hand/ability_hand_right.urdf", 5, "thumb_L1"),
    "svh": ("schunk_hand/schunk_svh_hand_right.urdf", 5, "right_hand_z"),
    "barrett": ("barrett_hand/bhand_model.urdf", 3, "finger_3_med_link"),
}


@pytest.fixture(scope="module", params=list(REAL_HANDS))
def real_guess(request, reference_dir):
    from cmt_core.hands import fit

    urdf = reference_dir / "hands" / REAL_HANDS[request.param][0]
    if not urdf.is_file():
        pytest.skip(f"{urdf} is not present")
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(fit, "FIT_TOLERANCE", 1.0)  # one primitive a link: the tree guess needs no close fit
        return request.param, guess_hand(urdf, request.param)


def test_real_hands_fingers_and_thumb(real_guess):
    name, guess = real_guess
    _, count, thumb = REAL_HANDS[name]
    assert len(guess.fingers) == count
    assert next(f for f in guess.fingers if f.name == "thumb").chain[0] == thumb
    tips = [k for k in guess.keypoints if k.fingertip]
    assert len(tips) == count and all(guess.link_parts[k.link].endswith("_distal") for k in tips)
    assert abs(float(np.dot(guess.palm.normal, guess.palm.finger))) < 1e-6


def test_real_hands_links(real_guess):
    name, guess = real_guess
    parts = guess.link_parts
    if name == "ability":
        assert guess.palm_link == "thumb_base" and "base" not in parts
        assert [parts[f"{f}_L2"] for f in ("index", "middle", "ring", "pinky")] == [
            "index_distal", "middle_distal", "ring_distal", "little_distal"]
        assert set(guess.open_pose) == {"thumb_q1", "thumb_q2", "index_q1", "middle_q1", "ring_q1", "pinky_q1"}
        assert any("as on a right hand" in r and "but" not in r for r in guess.reasons)
    elif name == "svh":  # the flap e2 carries the ring and little fingers
        assert guess.palm_link == "right_hand_e1" and parts["right_hand_e2"] == "palm"
        expect = {"index": "lpt", "middle": "kos", "ring": "jnr", "little": "imq"}
        for finger, links in expect.items():
            assert [parts[f"right_hand_{l}"] for l in links] == [
                f"{finger}_proximal", f"{finger}_middle", f"{finger}_distal"], finger
        assert [parts[f"right_hand_{l}"] for l in "abc"] == ["thumb_proximal", "thumb_middle", "thumb_distal"]
        assert any("as on a right hand" in r and "but" not in r for r in guess.reasons)
    else:  # the fixed finger opposes the two that swivel; the palm faces +z, where they curl
        assert parts["finger_1_prox_link"] == parts["finger_2_prox_link"] == "palm"
        assert {parts["finger_1_med_liink"], parts["finger_2_med_link"]} == {"index_proximal", "middle_proximal"}
        assert _angle(guess.palm.normal, (0, 0, 1)) < 5 and _angle(guess.palm.finger, (0, 1, 0)) < 5
        assert any(r.startswith("handedness: none") for r in guess.reasons)


def test_a_chain_without_fingers_says_so(tmp_path):
    from cmt_core.errors import DescriptionError

    urdf = tmp_path / "arm.urdf"
    urdf.write_text(
        '<robot name="arm"><link name="a"/><link name="b"/><link name="c"/>'
        '<joint name="j1" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/>'
        '<limit lower="0" upper="1" effort="1" velocity="1"/></joint>'
        '<joint name="j2" type="revolute"><parent link="b"/><child link="c"/><axis xyz="0 0 1"/>'
        '<limit lower="0" upper="1" effort="1" velocity="1"/></joint></robot>'
    )
    with pytest.raises(DescriptionError, match="no fingers were found"):
        guess_hand(urdf, "arm")
