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


# ----------------------------------------------------------------------------- the object mesh
TEMPLATES = __import__("pathlib").Path(__file__).resolve().parents[1] / "cmt_core" / "assets" / "templates"


def _grasps_on(tmp_path, hand, mesh_as_given, grasp_file):
    gs = GraspSet.from_poses(hand, random_pose(hand, 2, seed=3))
    gs.set_object(mesh_as_given, grasp_file)
    return save_grasp_file(gs, grasp_file)


def test_mesh_recorded_as_given_with_absolute_path_and_hash(tmp_path, hand, monkeypatch):
    import hashlib
    import os

    (tmp_path / "data").mkdir()
    mesh = tmp_path / "data" / "mug.obj"
    mesh.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    (tmp_path / "link").symlink_to(tmp_path / "data")  # the user names the mesh through a link
    monkeypatch.chdir(tmp_path)
    path = _grasps_on(tmp_path, hand, "link/mug.obj", tmp_path / "out" / "g.json")
    obj = json.loads(path.read_text())["object"]
    assert obj["mesh"] == os.path.join("..", "link", "mug.obj")  # relative to the file, the link kept
    assert obj["mesh_given"] == "link/mug.obj"
    assert obj["mesh_absolute"] == str(tmp_path / "link" / "mug.obj")
    assert obj["mesh_sha256"] == hashlib.sha256(mesh.read_bytes()).hexdigest()
    assert load_grasp_file(path).require_object_path() == tmp_path / "out" / ".." / "link" / "mug.obj"


def test_a_moved_file_finds_its_mesh_or_names_the_paths_it_tried(tmp_path, hand):
    (tmp_path / "data").mkdir()
    mesh = tmp_path / "data" / "mug.obj"
    mesh.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    path = _grasps_on(tmp_path, hand, str(mesh), tmp_path / "out" / "g.json")
    # the file moves deeper: its relative path breaks, the absolute one still holds
    away = tmp_path / "far" / "away"
    away.mkdir(parents=True)
    moved = path.rename(away / "g.json")
    assert not (away / ".." / "data" / "mug.obj").exists()
    assert load_grasp_file(moved).require_object_path() == mesh
    # the mesh moves next to it: found there
    mesh.rename(away / "mug.obj")
    assert load_grasp_file(moved).require_object_path() == away / "mug.obj"
    # and nowhere: the error names every path it tried
    (away / "mug.obj").unlink()
    with pytest.raises(GraspFileError) as err:
        load_grasp_file(moved).require_object_path()
    for tried in (away / ".." / "data" / "mug.obj", mesh, away / "mug.obj"):
        assert str(tried) in str(err.value)


def test_a_mesh_found_by_a_fallback_with_other_content_warns(tmp_path, hand):
    mesh = tmp_path / "data" / "mug.obj"
    mesh.parent.mkdir()
    mesh.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    path = _grasps_on(tmp_path, hand, str(mesh), tmp_path / "out" / "g.json")
    mesh.unlink()
    (tmp_path / "out" / "mug.obj").write_text("v 0 0 0\nv 2 0 0\nv 0 2 0\nf 1 2 3\n")
    with pytest.warns(UserWarning, match="differs from the one the file was written with"):
        assert load_grasp_file(path).object_path() == tmp_path / "out" / "mug.obj"


def test_files_without_the_new_object_keys_still_load(tmp_path, hand):
    raw = GraspSet.from_poses(hand, random_pose(hand, 1, seed=2), object_mesh="mug.obj").to_dict()
    assert raw["object"] == {"mesh": "mug.obj", "scale": 1.0}
    (tmp_path / "g.json").write_text(json.dumps(raw))
    back = load_grasp_file(tmp_path / "g.json")
    assert back.object_info == {} and back.object_path() == tmp_path / "mug.obj"


def test_cmt_show_of_a_moved_file(tmp_path, capsys):
    """A shipped template copied away without its mesh: cmt show says which paths it tried;
    with the mesh next to it, it draws."""
    import shutil

    from cmt_core.cli import main

    copy = tmp_path / "mug_grasps.json"
    shutil.copy(TEMPLATES / "mug_hold_handle_inspire.json", copy)
    assert main(["show", str(copy), "--out", str(tmp_path / "pictures")]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(tmp_path / "template_mug.ply") in err
    shutil.copy(TEMPLATES / "template_mug.ply", tmp_path / "template_mug.ply")
    assert main(["show", str(copy), "--grasps", "1", "--no-html", "--out", str(tmp_path / "pictures")]) == 0
    assert [p.suffix for p in (tmp_path / "pictures").iterdir()] == [".png"]


def test_wrong_kinds_of_file_say_what_they_are(tmp_path):
    import numpy as np

    from cmt_core.maps import MapsFileError, load_maps

    np.savez(tmp_path / "m.npz", contact=np.zeros((1, 8)))
    with pytest.raises(GraspFileError, match="is a maps file, not a grasp file; pass it to `cmt recover --maps`"):
        load_grasp_file(tmp_path / "m.npz")
    with pytest.raises(MapsFileError, match="is a grasp file, not a maps file.*cmt maps --grasps"):
        load_maps(TEMPLATES / "mug_hold_handle_inspire.json")
    with pytest.raises(GraspFileError, match="is a mesh, not a grasp file"):
        load_grasp_file(TEMPLATES / "template_mug.ply")
