"""Physical parameters of an evaluation (presets, TOML, CLI) and objects given as convex pieces.

- every result records the parameters it ran with, and they round-trip through result files;
- a grasp 5 cm from the object fails in every preset, in every available simulator;
- an object that is already a set of convex pieces (multi-body OBJ, folder of hulls) reaches
  the physics as those pieces, without CoACD.
"""

from __future__ import annotations

import functools
import json
import math

import numpy as np
import pytest
import torch

from cmt_core import build_registry
from cmt_core.sim.physics import PRESET_NAMES, ObjectPhysics, get_preset, load_protocol_config, preset_from_mapping
from cmt_core.sim.protocols import get_protocol
from cmt_core.testing.pinch import box_mesh, pinch_grasp

HALF = 0.0175  #: m, half edge of the test box
HAND = "shadowhand"


@functools.lru_cache(maxsize=None)
def registry():
    return build_registry()


@functools.lru_cache(maxsize=None)
def hand():
    return registry().load_hand(HAND, surface_points=512)


@functools.lru_cache(maxsize=None)
def pinch_pose():
    return pinch_grasp(hand(), HALF).pose


def far_pose(distance: float = 0.05) -> torch.Tensor:
    pose = pinch_pose()
    with torch.no_grad():
        c = hand().forward(pose).surface_points[0].mean(0)
    out = pose.clone()
    out[0, :3] += distance * c / c.norm()
    return out


def sapien_available() -> bool:
    return registry().simulator_spec("sapien").available()[0]


@pytest.fixture(autouse=True)
def _cache(tmp_path, monkeypatch):
    monkeypatch.setenv("CMT_CACHE_DIR", str(tmp_path / "cache"))


SIMS = [pytest.param("geometry", id="geometry"), pytest.param("sapien", id="sapien")]


# ---------------------------------------------------------------------- presets and files
def test_presets_are_valid_and_named_after_their_sources():
    assert {"cmt", "paper", "dexgraspnet", "dexgraspbench", "six_directions", "legacy"} <= set(PRESET_NAMES)
    cmt = get_preset("cmt")
    p = cmt.make_protocol()
    assert (p.name, p.trials, p.lift_height, p.max_displacement, p.hold_steps) == ("lift", 10, 0.10, 0.02, 60)
    assert cmt.object == ObjectPhysics(mass=0.1, density=500.0, friction=0.6)
    bench = get_preset("dexgraspbench").make_protocol()
    assert bench.name == "six_directions" and bench.max_rotation == pytest.approx(math.radians(15))
    assert get_preset("dexgraspnet").object.friction == 3.0 and get_preset("dexgraspnet").make_protocol().contact_at_end
    for name in PRESET_NAMES:
        d = get_preset(name).describe()
        assert json.loads(json.dumps(d)) == d


def test_protocol_config_file(tmp_path):
    f = tmp_path / "p.toml"
    f.write_text('preset = "dexgraspbench"\n[object]\nmass = 0.25\nfriction = 0.9\n[test]\nmax_rotation_deg = 30\n')
    pr = load_protocol_config(f)
    assert pr.object.mass == 0.25 and pr.object.friction == 0.9
    proto = pr.make_protocol()
    assert proto.max_rotation == pytest.approx(math.radians(30)) and proto.max_displacement == 0.05
    lift = preset_from_mapping({"object": {"density": 300.0}, "test": {"trials": 3, "lift_height": 0.2}})
    assert lift.object.mass is None and lift.object.density == 300.0
    assert lift.make_protocol().trials == 3 and lift.make_protocol().lift_height == 0.2
    with pytest.raises(ValueError, match="not both"):
        preset_from_mapping({"object": {"mass": 0.1, "density": 3.0}})
    with pytest.raises(ValueError, match="unknown"):
        preset_from_mapping({"test": {"hold_seconds": 2}})
    with pytest.raises(ValueError, match="unknown preset"):
        preset_from_mapping({"preset": "isaac"})
    (tmp_path / "bad.toml").write_text("[object\n")
    with pytest.raises(ValueError, match="not valid TOML"):
        load_protocol_config(tmp_path / "bad.toml")
    with pytest.raises(ValueError, match="max_displacement"):
        get_protocol("lift", max_displacement=-1.0)


@pytest.mark.parametrize("simulator", SIMS)
def test_results_record_their_parameters(simulator):
    if simulator == "sapien" and not sapien_available():
        pytest.skip("sapien not available")
    sim = registry().load_simulator(simulator, mass=0.07, friction=0.8)
    proto = get_protocol("lift", 1, max_displacement=0.03, gravity=9.0)
    res = sim.evaluate(hand(), torch.cat([pinch_pose(), far_pose()]), box_mesh(HALF), protocol=proto)
    for r in res:
        d = json.loads(json.dumps(r.to_dict()))
        p = d["parameters"]
        assert p["object"]["mass"] == pytest.approx(0.07) and p["object"]["mass_source"] == "fixed"
        assert p["object"]["friction"] == 0.8
        assert p["protocol"]["max_displacement"] == 0.03 and p["protocol"]["gravity"] == 9.0
        assert p["protocol"]["trials"] == 1 and p["protocol"]["name"] == "lift"
        back = type(r).from_dict(d)
        assert back.parameters == p
    if simulator == "sapien":
        assert res[0].extras["physics_mass"] == pytest.approx(0.07, rel=1e-6)


@pytest.mark.parametrize("simulator", SIMS)
@pytest.mark.parametrize("preset", PRESET_NAMES)
def test_grasp_five_centimetres_away_fails_in_every_preset(simulator, preset):
    if simulator == "sapien" and not sapien_available():
        pytest.skip("sapien not available")
    pr = get_preset(preset)
    sim = registry().load_simulator(simulator, **pr.object.options())
    proto = pr.make_protocol(2 if pr.protocol == "lift" else None)
    r = sim.evaluate(hand(), far_pose(0.05), box_mesh(HALF), protocol=proto)[0]
    assert r.error is None, r.error
    assert not r.success and not any(r.outcomes)
    assert r.parameters["protocol"]["name"] == pr.protocol


def test_rotation_limit_and_end_contact_decide_trials():
    if not sapien_available():
        pytest.skip("sapien not available")
    sim = registry().load_simulator("sapien")
    loose = sim.evaluate(hand(), pinch_pose(), box_mesh(HALF), protocol=get_protocol("lift", 1))[0]
    assert loose.success, loose.displacements
    turned = loose.extras["rotations"][0]
    strict = sim.evaluate(hand(), pinch_pose(), box_mesh(HALF), protocol=get_protocol("lift", 1, max_rotation=turned / 2))[0]
    assert not strict.success and strict.extras["rotations"][0] == pytest.approx(turned, abs=1e-4)
    kept = sim.evaluate(hand(), pinch_pose(), box_mesh(HALF), protocol=get_protocol("lift", 1, contact_at_end=True))[0]
    assert kept.success and kept.extras["contacts_at_end"][0] >= 2


def test_cli_evaluate_records_preset_and_overrides(tmp_path, capsys):
    from cmt_core.cli import main
    from cmt_core.grasp_file import GraspSet, save_grasp_file

    box_mesh(HALF).export(tmp_path / "box.obj")
    gf = save_grasp_file(GraspSet.from_poses(hand(), torch.cat([pinch_pose(), far_pose()]), object_mesh="box.obj"), tmp_path / "g.json")
    cfg = tmp_path / "p.toml"
    cfg.write_text('preset = "dexgraspbench"\n[object]\nfriction = 0.7\n')
    out = tmp_path / "eval.json"
    args = ["evaluate", "--grasps", str(gf), "--simulator", "geometry", "--protocol-config", str(cfg), "--mass", "0.05",
            "--out", str(out), "--no-progress"]
    assert main(args) == 0
    doc = json.loads(out.read_text())
    assert doc["protocol"] == "six_directions" and doc["parameters"]["preset"] == "dexgraspbench+file"
    assert doc["parameters"]["object"] == {"mass": 0.05, "density": 500.0, "friction": 0.7}
    assert doc["parameters"]["protocol"]["max_displacement"] == 0.05
    for r in doc["results"]:
        assert r["parameters"]["object"]["mass"] == pytest.approx(0.05) and r["parameters"]["object"]["friction"] == 0.7
        assert r["parameters"]["protocol"]["max_rotation"] == pytest.approx(math.radians(15))
    assert doc["results"][1]["success"] is False
    capsys.readouterr()
    assert main(["evaluate", "--grasps", str(gf), "--simulator", "geometry", "--trials", "1", "--out", str(out), "--no-progress"]) == 0
    doc = json.loads(out.read_text())
    assert doc["parameters"]["preset"] == "cmt" and doc["results"][0]["parameters"]["object"]["mass"] == pytest.approx(0.1)
    capsys.readouterr()
    assert main(["evaluate", "--grasps", str(gf), "--mass", "0.1", "--density", "100", "--no-progress"]) != 0
    assert "not both" in capsys.readouterr().err


# ---------------------------------------------------------------------- convex pieces
def _boxes():
    import trimesh

    a = trimesh.creation.box((0.03, 0.03, 0.03))
    b = trimesh.creation.box((0.03, 0.03, 0.03))
    b.apply_translation((0.03, 0.0, 0.0))  # touches a: shared corner positions
    c = trimesh.creation.box((0.02, 0.06, 0.02))
    c.apply_translation((0.0, 0.03, 0.0))  # overlaps a
    return [a, b, c]


def _write_multibody_obj(path, meshes):
    from cmt_core.sim.object_mesh import write_obj_bodies

    write_obj_bodies(path, meshes)


@pytest.mark.parametrize("layout", ["multibody_obj", "folder"])
def test_given_convex_pieces_are_not_decomposed_again(tmp_path, monkeypatch, layout):
    from cmt_core.sim.object_mesh import load_mesh_with_pieces
    from cmt_core.sim.object_geometry import PIECES_KEY

    boxes = _boxes()
    if layout == "folder":
        target = tmp_path / "hulls"
        target.mkdir()
        for i, m in enumerate(boxes):
            m.export(target / f"hull_{i}.obj")
    else:
        target = tmp_path / "object.obj"
        _write_multibody_obj(target, boxes)
    mesh = load_mesh_with_pieces(target, scale=0.5)
    pieces = mesh.metadata[PIECES_KEY]
    assert len(pieces) == 3
    assert np.ptp(np.concatenate(pieces), axis=0) == pytest.approx(np.ptp(mesh.vertices, axis=0))
    assert np.ptp(mesh.vertices, axis=0)[0] == pytest.approx(0.5 * 0.06)
    if not sapien_available():
        pytest.skip("sapien not available")
    import cmt_plugins.simulators.sapien_sim.decomposition as deco

    def no_coacd(*a, **k):
        raise AssertionError("coacd must not run on an object given as convex pieces")

    monkeypatch.setattr(deco, "_run_coacd", no_coacd)
    sim = registry().load_simulator("sapien")
    r = sim.evaluate(hand(), far_pose(), mesh, protocol=get_protocol("lift", 1))[0]
    assert r.error is None, r.error
    assert r.extras["collision_source"] == "given" and r.extras["convex_parts"] == 3


def test_non_convex_pieces_are_not_taken_as_given(tmp_path):
    import trimesh

    from cmt_core.sim.object_mesh import load_mesh_with_pieces
    from cmt_core.sim.object_geometry import PIECES_KEY
    from cmt_core.sim.pieces import is_convex_piece

    a, b, _ = _boxes()
    ell = trimesh.boolean.union([a, trimesh.creation.box((0.03, 0.09, 0.015))])
    assert not is_convex_piece(ell.vertices, ell.faces) and is_convex_piece(a.vertices, a.faces)
    _write_multibody_obj(tmp_path / "mixed.obj", [ell, b])
    assert PIECES_KEY not in load_mesh_with_pieces(tmp_path / "mixed.obj").metadata
    box_mesh(HALF).export(tmp_path / "one.obj")
    assert PIECES_KEY not in load_mesh_with_pieces(tmp_path / "one.obj").metadata


def test_physics_geometry_penetration_is_reported():
    """The result says how much deeper the hand starts in the physics pieces than in the mesh."""
    if not sapien_available():
        pytest.skip("sapien not available")
    from cmt_core.sim.object_geometry import PIECES_KEY

    sim = registry().load_simulator("sapien")
    same = sim.evaluate(hand(), pinch_pose(), box_mesh(HALF), protocol=get_protocol("lift", 1))[0]
    assert same.extras["collision_source"] == "convex mesh"
    assert same.extras["physics_geometry_deeper_by"] == pytest.approx(0.0, abs=2e-4)
    mesh = box_mesh(HALF)
    big = np.asarray(box_mesh(HALF).vertices).copy()
    big[:, 0] = np.where(big[:, 0] > 0, big[:, 0] + 0.003, big[:, 0])  # physics piece 3 mm wider on +x
    mesh.metadata[PIECES_KEY] = [big]
    wider = sim.evaluate(hand(), pinch_pose(), mesh, protocol=get_protocol("lift", 1))[0]
    assert wider.extras["collision_source"] == "given"
    assert wider.extras["physics_geometry_deeper_by"] == pytest.approx(0.003, abs=3e-4)
    assert wider.penetration == pytest.approx(same.penetration)  # the gate still checks the mesh
