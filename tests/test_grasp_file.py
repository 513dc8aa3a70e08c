"""Grasp files: round trip through JSON by joint name, with validation."""

from __future__ import annotations

import json

import pytest
import torch

from cmt_core.errors import GraspFileError, JointLimitError
from cmt_core.grasp_file import GraspSet, load_grasp_file, parse_grasp_dict, save_grasp_file
from cmt_core.testing import load_registered_hand, random_pose


@pytest.fixture(scope="module")
def hand():
    return load_registered_hand("inspire")


def test_round_trip(tmp_path, hand):
    poses = random_pose(hand, 5, seed=7)
    gs = GraspSet.from_poses(hand, poses, object_mesh="mug.obj", task="hold the mug", metrics=[{"coverage": 0.1 * i} for i in range(5)])
    path = save_grasp_file(gs, tmp_path / "g.json")
    raw = json.loads(path.read_text())
    assert raw["units"] == "m" and raw["hand"] == hand.name
    assert set(raw["grasps"][0]["joints"]) == set(hand.joint_names)
    back = load_grasp_file(path)
    assert back.task == "hold the mug" and back.object_path() == tmp_path / "mug.obj"
    again = back.poses(hand)
    s1, s2 = hand.forward(poses), hand.forward(again)
    assert torch.allclose(s1.surface_points, s2.surface_points, atol=1e-5)
    assert back.grasps[3].metrics["coverage"] == pytest.approx(0.3)


def test_joint_order_does_not_matter(tmp_path, hand):
    gs = GraspSet.from_poses(hand, random_pose(hand, 1, seed=8))
    raw = gs.to_dict()
    raw["grasps"][0]["joints"] = dict(reversed(list(raw["grasps"][0]["joints"].items())))
    back = parse_grasp_dict(raw, tmp_path / "x.json")
    assert torch.allclose(back.poses(hand), gs.poses(hand))


def test_wrong_hand_unknown_and_missing_joints(hand):
    gs = GraspSet.from_poses(hand, random_pose(hand, 1, seed=9))
    other = load_registered_hand("shadowhand")
    with pytest.raises(GraspFileError, match="not 'shadowhand'"):
        gs.poses(other)
    raw = gs.to_dict()
    raw["grasps"][0]["joints"]["bogus_joint"] = 0.0
    with pytest.raises(GraspFileError, match="unknown joint"):
        parse_grasp_dict(raw).poses(hand)
    raw = gs.to_dict()
    raw["grasps"][0]["joints"].pop(hand.joint_names[0])
    with pytest.raises(GraspFileError, match="missing"):
        parse_grasp_dict(raw).poses(hand)


def test_out_of_limits_and_bad_values(hand):
    gs = GraspSet.from_poses(hand, random_pose(hand, 1, seed=10))
    raw = gs.to_dict()
    name = hand.joint_names[0]
    raw["grasps"][0]["joints"][name] = 10.0
    with pytest.raises(JointLimitError, match=name):
        parse_grasp_dict(raw).poses(hand)
    raw = gs.to_dict()
    raw["grasps"][0]["root"]["translation"] = [0, float("nan"), 0]
    with pytest.raises(GraspFileError, match="NaN"):
        parse_grasp_dict(json.loads(json.dumps(raw)))
    raw = gs.to_dict()
    raw["units"] = "mm"
    with pytest.raises(GraspFileError, match="metres"):
        parse_grasp_dict(raw)


def test_corrupt_file(tmp_path):
    p = tmp_path / "bad.json"
    p.write_text("{not json")
    with pytest.raises(GraspFileError, match="not valid JSON"):
        load_grasp_file(p)
    with pytest.raises(GraspFileError, match="does not exist"):
        load_grasp_file(tmp_path / "missing.json")


def test_saved_files_follow_the_umask(tmp_path):
    """Atomic writes go through mkstemp (mode 0600); the result must get the usual mode."""
    import os

    from cmt_core.grasp_file import atomic_write_text, file_mode

    old = os.umask(0o022)
    try:
        atomic_write_text(tmp_path / "a.json", "{}")
        assert (tmp_path / "a.json").stat().st_mode & 0o777 == 0o644 == file_mode()
    finally:
        os.umask(old)
