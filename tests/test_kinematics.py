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
