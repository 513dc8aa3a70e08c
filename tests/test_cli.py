"""The command line: `cmt hands`, and `cmt maps` → `cmt recover` across hands."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
import trimesh

from cmt_core.cli import main
from cmt_core.grasp_file import GraspSet, load_grasp_file, save_grasp_file
from cmt_core.maps import load_maps, maps_from_hand
from cmt_core.objects.cloud import ObjectCloud
from cmt_core.recovery import constructive_grasp
from cmt_core.testing import load_registered_hand


def test_hands_json(capsys):
    assert main(["hands", "--json"]) == 0
    rows = {r["name"]: r for r in json.loads(capsys.readouterr().out)}
    assert {"shadowhand", "inspire", "mano"} <= set(rows)
    for name in ("shadowhand", "inspire", "mano"):
        r = rows[name]
        assert r["num_joints"] == len(r["joint_names"]) > 0
        assert r["plugin"] and r["distribution"].startswith("cmt")
        assert r["num_surface_points"] > 0 and r["num_keypoints"] > 0 and "palm" in r["parts_present"]
    assert rows["shadowhand"]["num_joints"] == 24 and rows["inspire"]["num_joints"] == 6


def test_unknown_hand_is_a_clear_error(capsys):
    assert main(["hands", "show", "no_such_hand"]) == 1
    err = capsys.readouterr().err
    assert "no_such_hand" in err and "shadowhand" in err


def test_maps_then_recover_with_another_hand(tmp_path, capsys):
    mesh = trimesh.creation.cylinder(radius=0.03, height=0.1, sections=48)
    mesh.export(tmp_path / "can.obj")
    shadow = load_registered_hand("shadowhand")
    cloud = ObjectCloud.from_mesh(mesh, 1024)
    pose = constructive_grasp(shadow, cloud.sdf("grid", resolution=48), cloud.points, torch.tensor([[1.0, 0, 0]]))
    save_grasp_file(GraspSet.from_poses(shadow, pose, object_mesh="can.obj", task="hold the can"), tmp_path / "g.json")
    assert main(["maps", "--grasps", str(tmp_path / "g.json"), "--out", str(tmp_path / "m.npz"), "--points", "1024",
                 "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["hand"] == "shadowhand" and info["grasps"] == 1 and info["points"] == 1024
    assert info["points_in_contact_mean"] > 0 and 0 < info["contact_mass_mean"] < 1
    out = tmp_path / "inspire.json"
    code = main([
        "recover", "--maps", str(tmp_path / "m.npz"), "--object", str(tmp_path / "can.obj"), "--hand", "inspire",
        "--steps", "60", "--restarts", "2", "--out", str(out), "--json", "--no-progress",
    ])
    assert code == 0
    captured = capsys.readouterr()
    summary = json.loads(captured.out)
    assert "%|" not in captured.err  # no progress bar
    assert summary["hand"] == "inspire" and summary["grasps"] == 1 and summary["out"] == str(out)
    assert summary["contact_mass"] == pytest.approx(info["contact_mass_mean"], abs=1e-4)
    gs = load_grasp_file(out)
    assert gs.hand == "inspire" and len(gs.grasps) == 1
    assert gs.extra["selection_rule"] == "learned"  # inspire ships a selection model
    assert gs.object_path().resolve() == (tmp_path / "can.obj").resolve()
    metrics = gs.grasps[0].metrics
    assert {"penetration_mm", "coverage", "contact_error", "energy", "contact_parts", "contact_mass", "ok"} <= set(metrics)
    assert metrics["ok"] == (metrics["max_penetration_mm"] <= 5.0 and metrics["contact_parts"] >= 2)
    assert metrics["max_penetration_mm"] == max(metrics["penetration_mm"], metrics["hand_in_object_mm"])
    assert summary["ok"] == int(metrics["ok"])
    gs.poses(load_registered_hand("inspire"))  # joints by name, within limits
    assert gs.extra["pair_candidates"] == 0
    # the object-in-hand term re-choosing its pairs at every step: recorded, and within the gate
    watched = tmp_path / "inspire_watched.json"
    assert main(["recover", "--maps", str(tmp_path / "m.npz"), "--object", str(tmp_path / "can.obj"), "--hand",
                 "inspire", "--steps", "60", "--restarts", "2", "--pair-candidates", "512", "--out", str(watched),
                 "--no-progress"]) == 0
    capsys.readouterr()
    again = load_grasp_file(watched)
    assert again.extra["pair_candidates"] == 512
    assert again.grasps[0].metrics["max_penetration_mm"] <= 5.0
    # restarts chosen again by a short simulation on the object's mesh: recorded per grasp
    checked = tmp_path / "inspire_checked.json"
    assert main(["recover", "--maps", str(tmp_path / "m.npz"), "--object", str(tmp_path / "can.obj"), "--hand",
                 "inspire", "--steps", "60", "--restarts", "2", "--selection", "sim", "--check-simulator", "geometry",
                 "--check-trials", "2", "--out", str(checked), "--no-progress"]) == 0
    capsys.readouterr()
    sim = load_grasp_file(checked)
    assert sim.extra["selection"] == "sim" and sim.extra["selection_rule"] == "physics"
    assert sim.extra["sim_check"] == {"candidates": 3, "trials": 2, "simulator": "geometry", "protocol": "lift"}
    verdict = sim.grasps[0].metrics["sim_check"]
    assert verdict["simulator"] == "geometry" and verdict["checked"] == 2 and len(verdict["rates"]) == 2
    assert verdict["rate"] == max(verdict["rates"]) and all(0 <= r <= 1 for r in verdict["rates"])


@pytest.mark.parametrize("energy", ["physics", "paper"])
@pytest.mark.parametrize("target", ["inspire", "mano"])
def test_shadowhand_mug_grasps_recovered_by_another_hand(tmp_path, target, energy):
    """`cmt maps` on the shipped ShadowHand mug grasps, then `cmt recover --hand H`: the
    recovered grasps touch the mug where the maps say. The paper's energy follows the maps
    closely (contact error <= 0.1) but does not see the mug inside the hand; the physics
    energy (its restarts ranked by energy within the gate, ``--selection physics``) keeps both
    penetrations within 2 mm and closes three or more parts on the mug."""
    templates = Path(__file__).resolve().parents[1] / "cmt_core" / "assets" / "templates"
    maps = tmp_path / "maps.npz"
    assert main(["maps", "--grasps", str(templates / "mug_hold_handle_shadowhand.json"), "--out", str(maps)]) == 0
    out = tmp_path / f"{target}.json"
    assert main(["recover", "--maps", str(maps), "--object", str(templates / "template_mug.ply"),
                 "--hand", target, "--energy", energy, "--out", str(out)]
                + (["--selection", "physics"] if energy == "physics" else [])) == 0
    gs = load_grasp_file(out)
    assert gs.extra["selection_rule"] == energy.replace("paper", "energy")
    source = load_maps(maps)
    hand = load_registered_hand(target)
    poses = gs.poses(hand)
    points = source.points
    with torch.no_grad():
        got = maps_from_hand(hand, hand.forward(poses), points, source.normals)
    wanted = source.contact > 0.5
    for i, grasp in enumerate(gs.grasps):
        m = grasp.metrics
        if energy == "paper":
            assert m["contact_error"] <= 0.1
        else:
            assert m["penetration_mm"] <= 2.0 and m["hand_in_object_mm"] <= 2.0
            assert m["contact_parts"] >= 3
        # the recovered hand touches where the maps say: most of the maps' contact points
        # lie within 1 cm of a point the recovered hand touches (another hand's fingers
        # land a little apart)
        touched = points[got.contact[i] > 0.5]
        assert len(touched) > 0
        gap = torch.cdist(points[wanted[i]], touched).min(-1).values
        assert float((gap < 0.01).float().mean()) > 0.5


# ----------------------------------------------------------------------------- unwritable outputs
#: every writing command, with its output under BAD (a path whose parent is a regular file)
WRITING_COMMANDS = {
    "transfer": ["transfer", "--template", "t.json", "--object", "o.obj", "--task", "hold it", "--out", "BAD/g.json"],
    "demo": ["demo", "--out", "BAD/demo"],
    "maps": ["maps", "--grasps", "g.json", "--out", "BAD/m.npz"],
    "recover": ["recover", "--maps", "m.npz", "--object", "o.obj", "--hand", "mano", "--out", "BAD/r.json"],
    "show": ["show", "g.json", "--out", "BAD/pictures"],
    "evaluate": ["evaluate", "--grasps", "g.json", "--out", "BAD/e.json"],
    "synthesize": ["synthesize", "--hand", "mano", "--object", "o.obj", "--out", "BAD/s.json"],
    "data": ["data", "build", "--out", "BAD/data"],
    "train": ["train", "--data", "pairs", "--out", "BAD/run"],
    "bench": ["bench", "--out", "BAD/bench"],
}


@pytest.mark.parametrize("command", list(WRITING_COMMANDS))
def test_unwritable_output_fails_first_in_one_line(command, tmp_path, capsys):
    import time

    blocker = tmp_path / "notes.txt"
    blocker.write_text("a regular file, not a folder\n")
    argv = [a.replace("BAD", str(blocker)) for a in WRITING_COMMANDS[command]]
    t0 = time.perf_counter()
    code = main(argv)
    seconds = time.perf_counter() - t0
    err = capsys.readouterr().err
    assert code == 1
    assert seconds < 1.0  # before any input is read or model loaded
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert str(blocker) in err and "not a folder" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt"]  # nothing written


def test_train_entry_point_checks_its_output_too(tmp_path, capsys):
    from cmt_core.cli.train import main as train_main

    blocker = tmp_path / "f"
    blocker.write_text("")
    assert train_main(["--data", "pairs", "--out", str(blocker)]) == 1
    err = capsys.readouterr().err
    assert str(blocker) in err and "not a folder" in err


def test_transfer_refuses_a_folder_where_its_maps_file_goes(tmp_path, capsys):
    (tmp_path / "g.maps.npz").mkdir()
    argv = [a.replace("BAD", str(tmp_path)) for a in WRITING_COMMANDS["transfer"]]
    assert main(argv) == 1
    err = capsys.readouterr().err
    assert "g.maps.npz" in err and "is a folder" in err


def test_output_check_creates_nothing_and_accepts_new_folders(tmp_path):
    from cmt_core.errors import OutputError
    from cmt_core.output_paths import check_output_dir, check_output_file, check_outputs

    check_outputs(files=[tmp_path / "new" / "deeper" / "g.json", None], dirs=[tmp_path / "pictures"])
    assert list(tmp_path.iterdir()) == []
    (tmp_path / "g.json").write_text("{}")
    check_output_file(tmp_path / "g.json")  # an existing file may be replaced
    assert (tmp_path / "g.json").read_text() == "{}"
    with pytest.raises(OutputError, match="not a folder"):
        check_output_dir(tmp_path / "g.json")
    with pytest.raises(OutputError, match="is a folder"):
        check_output_file(tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["g.json"]
