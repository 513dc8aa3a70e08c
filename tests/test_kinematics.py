"""The level-by-level FK agrees with pytorch-kinematics, on every URDF hand and the reference URDFs."""

from __future__ import annotations

import pytest
import torch

from cmt_core import build_registry
from cmt_core.hands.description import parse_urdf
from cmt_core.hands.kinematics import LevelKinematics
from cmt_core.testing import load_registered_hand, random_pose

URDF_HANDS = [n for n in build_registry().hand_names() if load_registered_hand(n).urdf_path() is not None]


@pytest.mark.parametrize("name", URDF_HANDS)
def test_levels_match_pytorch_kinematics(name):
    hand = load_registered_hand(name)
    pose = random_pose(hand, 32, seed=11)
    full = hand.expand_joints(pose[:, 9:])
    frames = hand.chain.forward_kinematics(full)
    ours = hand._levels(full)
    for i, link in enumerate(hand.link_names):
        assert torch.allclose(ours[:, i], frames[link].get_matrix(), atol=1e-5), link


@pytest.mark.parametrize("relpath", ["hands/shadow_hand/shadow_hand_right.urdf", "hands/inspire_hand/inspire_hand_right.urdf"])
def test_levels_on_reference_urdfs(reference_dir, relpath):
    import pytorch_kinematics as pk

    path = reference_dir / relpath
    facts = parse_urdf(path)
    chain = pk.build_chain_from_urdf(path.read_bytes())
    names = list(chain.get_joint_parameter_names())
    links = list(facts.links)
    fk = LevelKinematics(facts, names, links)
    lo, hi = chain.get_joint_limits()
    lo, hi = torch.as_tensor(lo, dtype=torch.float32), torch.as_tensor(hi, dtype=torch.float32)
    q = lo + (hi - lo) * torch.rand(16, len(names), generator=torch.Generator().manual_seed(0))
    ours = fk(q)
    ref = chain.forward_kinematics(q)
    for i, link in enumerate(links):
        assert torch.allclose(ours[:, i], ref[link].get_matrix(), atol=1e-5), link


@pytest.mark.parametrize("name", URDF_HANDS)
def test_backends_agree_on_link_transforms_and_gradients(name):
    """The default levels backend (root pose folded in) and pytorch-kinematics give the same
    world transforms and the same pose gradients."""
    hand = load_registered_hand(name)
    assert hand.fk == "levels"
    pose = random_pose(hand, 8, seed=5).requires_grad_(True)
    weights = torch.randn(8, len(hand.link_names), 4, 4, generator=torch.Generator().manual_seed(1))
    grads = {}
    for backend in ("levels", "pytorch-kinematics"):
        hand.fk = backend
        try:
            T = hand.link_transforms(pose)
            (g,) = torch.autograd.grad((T * weights).sum(), pose)
        finally:
            hand.fk = "levels"
        grads[backend] = (T.detach(), g)
    (T1, g1), (T2, g2) = grads.values()
    assert torch.allclose(T1, T2, atol=1e-5)
    assert g1.abs().max() > 0.1
    assert torch.allclose(g1, g2, atol=1e-4, rtol=1e-4)


_ALL_JOINT_TYPES = """<robot name="kinds">
  <link name="base"/><link name="a"/><link name="b"/><link name="c"/><link name="d"/><link name="e"/>
  <joint name="slide" type="prismatic"><parent link="base"/><child link="a"/>
    <origin xyz="0.01 0.02 0.03" rpy="0.3 -0.2 0.1"/><axis xyz="0.6 0 0.8"/><limit lower="-0.05" upper="0.05" effort="1" velocity="1"/></joint>
  <joint name="hinge" type="revolute"><parent link="a"/><child link="b"/>
    <origin xyz="0 0.04 0" rpy="0 0.5 0"/><axis xyz="0 1 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
  <joint name="weld" type="fixed"><parent link="b"/><child link="c"/><origin xyz="0.02 0 0.01" rpy="1.0 0 0.4"/></joint>
  <joint name="spin" type="continuous"><parent link="c"/><child link="d"/><origin xyz="0 0 0.03"/><axis xyz="0 0 1"/></joint>
  <joint name="side" type="revolute"><parent link="a"/><child link="e"/>
    <origin xyz="0 -0.03 0" rpy="0.2 0 0"/><axis xyz="1 0 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
</robot>
"""


def test_levels_on_every_joint_type(tmp_path):
    """Prismatic (oblique axis), revolute, fixed and continuous joints, and a link with two
    children, against pytorch-kinematics."""
    import pytorch_kinematics as pk

    path = tmp_path / "kinds.urdf"
    path.write_text(_ALL_JOINT_TYPES)
    facts = parse_urdf(path)
    chain = pk.build_chain_from_urdf(path.read_bytes())
    names = list(chain.get_joint_parameter_names())
    assert sorted(names) == ["hinge", "side", "slide", "spin"]
    fk = LevelKinematics(facts, names, list(facts.links))
    q = torch.rand(16, len(names), generator=torch.Generator().manual_seed(3)) * 2 - 1
    q[:, names.index("slide")] *= 0.05
    ours = fk(q)
    ref = chain.forward_kinematics(q)
    for i, link in enumerate(facts.links):
        assert torch.allclose(ours[:, i], ref[link].get_matrix(), atol=1e-6), link
    assert not torch.allclose(ours[0, facts.links.index("a")], ours[1, facts.links.index("a")]), "the slide moves"
