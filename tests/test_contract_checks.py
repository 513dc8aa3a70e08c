"""The hand contract's own checks: what they measure and what their failures say."""

from __future__ import annotations

import dataclasses

import pytest

import hand_urdfs
from cmt_core import build_registry
from cmt_core.hands.articulated import Keypoint
from cmt_core.hands.description import HandDescription
from cmt_core.hands.model import PalmFrame
from cmt_core.hands.urdf_hand import URDFHand
from cmt_core.testing import HandContractTests

INSPIRE = build_registry().hand_spec("inspire")
#: a pose at which Inspire's thumb tip presses 5.6 mm into the index finger
PRESSED = {"thumb_proximal_yaw_joint": 0.6451, "thumb_proximal_pitch_joint": 0.5578, "index_proximal_joint": 1.2449,
           "middle_proximal_joint": 0.1478, "ring_proximal_joint": 1.3214, "pinky_proximal_joint": 1.0226}


def _inspire_description() -> HandDescription:
    from cmt_plugins.hands.inspire import DESCRIPTION

    return HandDescription.from_file(DESCRIPTION)


def test_fingertip_is_measured_against_its_own_link():
    hand = INSPIRE.load()
    state = hand.forward(hand.make_pose(joints=hand.joints_from_dict(PRESSED)[None]))
    k = hand.keypoint_names.index("thumb_tip")
    whole = hand.signed_distance(state, state.keypoints[:, k : k + 1])[0, 0]
    own = hand.keypoint_distances(state)[0, k]
    assert whole < -0.003, "at this pose the tip is inside another link"
    assert own.abs() < 0.001, "but on its own link's surface"
    HandContractTests().test_fingertips_on_their_own_links(hand)  # passes


def test_keypoint_off_its_link_is_named():
    desc = _inspire_description()
    moved = tuple(dataclasses.replace(k, xyz=(k.xyz[0] - 0.02, k.xyz[1] + 0.02, k.xyz[2])) if k.name == "index_tip" else k
                  for k in desc.keypoints)
    hand = URDFHand(dataclasses.replace(desc, keypoints=moved), surface_points=256)
    with pytest.raises(AssertionError, match=r"'index_tip' lies .* its own link 'index_tip'.*off its link"):
        HandContractTests().test_fingertips_on_their_own_links(hand)


def test_fingertip_on_an_unfitted_mesh_link_names_the_mesh(tmp_path):
    """A fingertip on a link that collides only by a mesh cmt did not fit (the link is mapped
    to no part) fails naming the mesh-only collision and the fix."""
    from cmt_core.hands.guess import guess_hand

    urdf = hand_urdfs.mesh_fingertip_hand(tmp_path)
    desc = guess_hand(urdf, "meshhand").description(tmp_path / "meshhand.toml")
    unmapped = {l: p for l, p in desc.link_parts.items() if l != "index_distal"}
    hand = URDFHand(dataclasses.replace(desc, link_parts=unmapped), surface_points=128)
    assert "index_distal" in hand.unmodelled_meshes and "index_distal" not in hand.approximated
    with pytest.raises(pytest.fail.Exception, match=r"'index_tip' is on link 'index_distal'.*only a mesh.*fit-primitives"):
        HandContractTests().test_fingertips_on_their_own_links(hand)


def test_fingertip_on_a_link_without_geometry_says_so(tmp_path):
    """A fingertip on a frame that moves on its own joint and has no geometry (not a tip frame
    fixed to the pad's link) fails saying so."""
    from cmt_core.hands.guess import guess_hand

    urdf = hand_urdfs.mesh_fingertip_hand(tmp_path)
    urdf.write_text(urdf.read_text().replace("</robot>", (
        '<link name="index_marker"/><joint name="marker" type="revolute"><parent link="index_distal"/>'
        '<child link="index_marker"/><origin xyz="0 0 0.03"/><axis xyz="1 0 0"/>'
        '<limit lower="0" upper="1" effort="1" velocity="1"/></joint></robot>')))
    desc = guess_hand(urdf, "meshhand").description(tmp_path / "meshhand.toml")
    moved = tuple(dataclasses.replace(k, link="index_marker", xyz=(0.0, 0.0, 0.0)) if k.name == "index_tip" else k
                  for k in desc.keypoints)
    hand = URDFHand(dataclasses.replace(desc, keypoints=moved), surface_points=128)
    with pytest.raises(pytest.fail.Exception, match=r"'index_tip' is on link 'index_marker'.*no collision geometry"):
        HandContractTests().test_fingertips_on_their_own_links(hand)


def test_palm_normal_into_the_hand_is_named():
    desc = _inspire_description()
    p = desc.palm
    flipped = PalmFrame(p.centre, tuple(-x for x in p.normal), p.finger)
    hand = URDFHand(dataclasses.replace(desc, palm=flipped), surface_points=256)
    with pytest.raises(AssertionError, match="points into the hand.*flip \\[palm\\] normal"):
        HandContractTests().test_palm_normal_points_out_of_the_hand(hand)
    HandContractTests().test_palm_normal_points_out_of_the_hand(INSPIRE.load())


def test_mapped_links_without_primitives_say_why():
    desc = _inspire_description()
    only_tip = {"index_tip": desc.link_parts["index_tip"]}  # a link with no collision geometry
    with pytest.raises(ValueError, match="no collision primitive lies on a link with a canonical part.*map links that collide"):
        URDFHand(dataclasses.replace(desc, link_parts=only_tip, keypoints=desc.keypoints[:0] + (
            Keypoint("t", "index_tip", (0, 0, 0), True),)), surface_points=64)
