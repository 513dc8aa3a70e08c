"""Simulators: physical outcomes of reference pinches, failures, determinism, errors, CLI.

Parametrized over every registered hand and every registered simulator; SAPIEN tests skip
when SAPIEN is not available (capability, via the spec's ``available()``). Trials are few
(lift trials=2) to keep the file fast; coacd runs with a temporary cache.
"""

from __future__ import annotations

import functools
import importlib
import json
import math
import tempfile

import numpy as np
import pytest
import torch

from cmt_core import build_registry
from cmt_core.errors import PluginError
from cmt_core.sim import GraspResult, get_protocol, summarize, trial_rotations
from cmt_core.sim.object_geometry import ObjectGeometry
from cmt_core.testing.pinch import box_mesh, perturb_poses, pinch_grasp
from cmt_core.sim.protocols import SIX_DIRECTIONS
from cmt_core.sim.squeeze import PUSH_DISTANCE, squeeze_joints

HALF = 0.0175  #: m, half edge of the test box (a 3.5 cm cube; the default object mass is 0.1 kg)
LIFT_TRIALS = 2
SIM_MODULES = ("cmt_plugins.simulators.sapien_sim", "cmt_plugins.simulators.geometry")


def _sim_modules():
    return [importlib.import_module(m) for m in SIM_MODULES]


@functools.lru_cache(maxsize=None)
def registry():
    """The full registry; cmt's simulator plugins are added explicitly until they are entry points.

    Falls back to the example gripper alone when the built-in hands cannot load yet.
    """
    try:
        reg = build_registry()
    except PluginError:
        import cmt_gripper3

        return build_registry(autoload=False, builtins=False, plugins=[cmt_gripper3, *_sim_modules()])
    missing = [m for m, n in zip(_sim_modules(), ("sapien", "geometry")) if n not in reg.simulator_names()]
    if missing:
        reg = build_registry(plugins=missing)
    return reg


HANDS = registry().hand_names()
SIMULATORS = registry().simulator_names()


@pytest.fixture(autouse=True, scope="module")
def _module_setup(tmp_path_factory):
    """A private coacd cache; one torch thread (the hand models' tensors are small)."""
    mp = pytest.MonkeyPatch()
    mp.setenv("CMT_CACHE_DIR", str(tmp_path_factory.mktemp("cmt_cache")))
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)
    mp.undo()


TEST_SURFACE_POINTS = 512  #: fewer samples than the hands' defaults keep the file fast


@functools.lru_cache(maxsize=None)
def load_hand(name: str):
    try:  # ``surface_points`` is an option most hand loaders take; fall back if not
        return registry().load_hand(name, surface_points=TEST_SURFACE_POINTS)
    except TypeError:
        return registry().load_hand(name)


@functools.lru_cache(maxsize=None)
def load_simulator(name: str):
    return registry().load_simulator(name)


@functools.lru_cache(maxsize=None)
def pinch(name: str):
    hand = load_hand(name)
    if len(hand.fingertip_names) < 2:
        return None
    return pinch_grasp(hand, HALF)


@pytest.fixture(params=[pytest.param(n, id=n) for n in HANDS])
def hand_name(request):
    return request.param


@pytest.fixture(params=[pytest.param(n, id=n) for n in SIMULATORS])
def simulator_name(request):
    ok, why = registry().simulator_spec(request.param).available()
    if not ok:
        pytest.skip(f"simulator {request.param} not available: {why}")
    return request.param


@pytest.fixture(params=["lift", "six_directions"])
def protocol(request):
    return request.param


def _can_simulate(hand, simulator_name) -> bool:
    if simulator_name != "sapien":
        return True
    if hand.urdf_path() is not None:
        return True
    with tempfile.TemporaryDirectory() as tmp:
        return hand.export_urdf(tmp) is not None


def _pinch_or_skip(hand_name, simulator_name=None):
    hand = load_hand(hand_name)
    pg = pinch(hand_name)
    if pg is None:
        pytest.skip(f"{hand_name} has fewer than two fingertips: no pinch")
    if simulator_name is not None and not _can_simulate(hand, simulator_name):
        pytest.skip(f"{hand_name} has no URDF and no export_urdf: not simulable in {simulator_name}")
    return hand, pg


def _away(hand, pose, distance):
    """The pose moved ``distance`` away from the box, along centre → hand surface centroid."""
    with torch.no_grad():
        c = hand.forward(pose).surface_points[0].mean(0)
    out = pose.clone()
    out[0, :3] += distance * c / c.norm()
    return out


def _pushed_in(hand, pose, depth):
    """The pose moved ``depth`` along −x: the first pinching fingertip (on the +x face) goes in."""
    out = pose.clone()
    out[0, 0] -= depth
    return out


@functools.lru_cache(maxsize=None)
def batch_results(hand_name, simulator_name, protocol):
    """[pinch, 5 cm away, 2 cm inside, NaN pose] evaluated once per (hand, simulator, protocol)."""
    hand = load_hand(hand_name)
    pg = pinch(hand_name)
    nan = pg.pose.clone()
    nan[0, 4] = float("nan")
    poses = torch.cat([pg.pose, _away(hand, pg.pose, 0.05), _pushed_in(hand, pg.pose, 0.02), nan])
    trials = LIFT_TRIALS if protocol == "lift" else None
    return load_simulator(simulator_name).evaluate(hand, poses, box_mesh(HALF), protocol=protocol, seed=0, trials=trials)


# ---------------------------------------------------------------------- reference grasp
def test_pinch_touches_the_box(hand_name):
    hand, pg = _pinch_or_skip(hand_name)
    # a few primitives (flat cylinder caps meeting a face at an angle) cannot touch a face
    # without a rim dipping in, so the helper's own tolerance is 2 mm, not zero
    assert max(abs(g) for g in pg.gaps) < 2e-3, f"pinching parts should touch the box, gaps {pg.gaps}"
    assert pg.penetration < 2e-3
    assert pg.face_error < 2e-3, "each fingertip should touch its own face, away from the edges"


# ---------------------------------------------------------------------- physical outcomes
def test_pinch_succeeds(hand_name, simulator_name, protocol):
    _pinch_or_skip(hand_name, simulator_name)
    r = batch_results(hand_name, simulator_name, protocol)[0]
    assert r.error is None, r.error
    assert r.success, f"pinch should hold: outcomes {r.outcomes}, displacements {r.displacements}, extras {r.extras}"
    assert r.success_rate >= 0.5
    assert r.contacts >= 2
    assert r.penetration < 3e-3


HEAVY_DENSITY = 4000.0  #: kg/m³: the 3.5 cm test box weighs 171 g


def test_sapien_pinch_holds_a_heavy_box(hand_name):
    """In SAPIEN the squeeze presses hard enough to hold 171 g in every gravity direction.

    Holding it by friction (μ = 0.6) needs about 1.4 N of normal force per fingertip. This
    fails when the joint drives cannot pass their torque on to the contact (light finger
    links without armature: every hand pressed with about 1 N and dropped the box).
    SAPIEN only: the geometry backend's 10 N bound on the total normal force rejects some
    two-fingertip pinches of this box (MANO's) by design."""
    if "sapien" not in SIMULATORS or not registry().simulator_spec("sapien").available()[0]:
        pytest.skip("sapien not available")
    hand, pg = _pinch_or_skip(hand_name, "sapien")
    sim = registry().load_simulator("sapien", mass=None, density=HEAVY_DENSITY)
    r = sim.evaluate(hand, pg.pose, box_mesh(HALF), protocol="six_directions", seed=0)[0]
    assert r.error is None, r.error
    assert r.success, f"{hand_name} should hold a 171 g box: outcomes {r.outcomes}, displacements {r.displacements}"


def test_hand_away_from_object_fails(hand_name, simulator_name, protocol):
    _pinch_or_skip(hand_name, simulator_name)
    r = batch_results(hand_name, simulator_name, protocol)[1]
    assert r.error is None, r.error
    assert not r.success and r.success_rate == 0.0
    assert r.contacts == 0 and r.coverage == 0.0
    if simulator_name == "sapien":
        assert all(d > get_protocol(protocol).max_displacement for d in r.displacements)


def test_hand_inside_object_fails(hand_name, simulator_name, protocol):
    _pinch_or_skip(hand_name, simulator_name)
    r = batch_results(hand_name, simulator_name, protocol)[2]
    assert r.error is None, r.error
    assert r.penetration > 0.01
    assert not r.success and not any(r.outcomes)


def test_nan_pose_is_an_error_and_the_batch_completes(hand_name, simulator_name, protocol):
    _pinch_or_skip(hand_name, simulator_name)
    res = batch_results(hand_name, simulator_name, protocol)
    assert len(res) == 4
    assert res[3].error is not None and "NaN" in res[3].error
    assert not res[3].success and res[3].outcomes == []
    assert res[0].error is None


def test_trial_count_matches_protocol(hand_name, simulator_name, protocol):
    _pinch_or_skip(hand_name, simulator_name)
    r = batch_results(hand_name, simulator_name, protocol)[0]
    expected = LIFT_TRIALS if protocol == "lift" else 6
    assert len(r.outcomes) == len(r.displacements) == expected
    assert r.simulator == simulator_name and r.protocol == protocol


def test_same_seed_same_verdicts(hand_name, simulator_name):
    hand, pg = _pinch_or_skip(hand_name, simulator_name)
    poses = perturb_poses(hand, pg.pose, 2, translation=0.002, rotation=0.03, joints=0.03, seed=5)
    sim = load_simulator(simulator_name)
    a = sim.evaluate(hand, poses, box_mesh(HALF), protocol="lift", seed=7, trials=LIFT_TRIALS)
    b = sim.evaluate(hand, poses, box_mesh(HALF), protocol="lift", seed=7, trials=LIFT_TRIALS)
    assert [r.outcomes for r in a] == [r.outcomes for r in b]
    assert [r.displacements for r in a] == [r.displacements for r in b]
    assert [r.penetration for r in a] == [r.penetration for r in b]


def test_hand_without_urdf_cannot_be_simulated_in_sapien(hand_name):
    if "sapien" not in SIMULATORS or not registry().simulator_spec("sapien").available()[0]:
        pytest.skip("sapien not available")
    hand, pg = _pinch_or_skip(hand_name)

    class NoURDF:  # the same hand, minus every way to a URDF
        def __init__(self, inner):
            self._inner = inner

        def __getattr__(self, name):
            return getattr(self._inner, name)

        def urdf_path(self):
            return None

        def export_urdf(self, directory):
            return None

    res = load_simulator("sapien").evaluate(NoURDF(hand), pg.pose, box_mesh(HALF), protocol="lift", trials=1)
    assert res[0].error is not None and "cannot be simulated" in res[0].error


def test_sapien_scene_matches_hand_kinematics(hand_name):
    """Joints set by name in SAPIEN put every link where the hand model puts it."""
    if "sapien" not in SIMULATORS or not registry().simulator_spec("sapien").available()[0]:
        pytest.skip("sapien not available")
    hand = load_hand(hand_name)
    if not _can_simulate(hand, "sapien") or not hasattr(hand, "link_transforms"):
        pytest.skip(f"{hand_name}: no URDF or no link transforms to compare")
    from cmt_core.testing import random_pose
    from cmt_plugins.simulators.sapien_sim.simulator import urdf_joint_targets

    sim = load_simulator("sapien")
    pose = random_pose(hand, 1, seed=11)
    mount, root = sim.mount(hand)
    joints = urdf_joint_targets(hand, pose[0, 9:])
    R = trial_rotations(get_protocol("lift", 1), seed=3)[0]
    far_object = [np.asarray(box_mesh(0.01).vertices + 1.0, dtype=np.float32)]
    ts = sim.build_scene(mount, root, joints, joints, far_object, R, hand.root_transform(pose)[0].double().numpy())
    W = np.eye(4)
    W[:3, :3] = R
    model = {n: W @ T for n, T in zip(hand.link_names, hand.link_transforms(pose)[0].detach().double().numpy())}
    compared = 0
    for link in ts.hand_links:
        if link.name in model:
            assert np.allclose(link.entity_pose.to_transformation_matrix(), model[link.name], atol=1e-4), link.name
            compared += 1
    assert compared >= min(len(model), 3)


# ---------------------------------------------------------------------- objects
@pytest.mark.parametrize(
    "mesh_kind", ["empty", "flat"],
)
def test_bad_mesh_gives_error_results(simulator_name, mesh_kind):
    import trimesh

    name = HANDS[0]
    hand, pg = _pinch_or_skip(name, simulator_name)
    if mesh_kind == "empty":
        mesh = trimesh.Trimesh()
    else:  # a single triangle: nothing to decompose, no volume
        mesh = trimesh.Trimesh(vertices=[[0, 0, 0], [0.03, 0, 0], [0, 0.03, 0]], faces=[[0, 1, 2]])
    res = load_simulator(simulator_name).evaluate(hand, pg.pose.repeat(3, 1), mesh, protocol="lift", trials=1)
    assert len(res) == 3
    assert all(r.error and "object cannot be simulated" in r.error for r in res)
    assert all(not r.success for r in res)


def test_convex_decomposition_is_cached(tmp_path, monkeypatch):
    if "sapien" not in SIMULATORS or not registry().simulator_spec("sapien").available()[0]:
        pytest.skip("sapien not available")
    import trimesh

    from cmt_plugins.simulators.sapien_sim.decomposition import DecompositionSettings, cache_dir, convex_parts

    monkeypatch.setenv("CMT_CACHE_DIR", str(tmp_path))
    a = trimesh.creation.box((0.03, 0.03, 0.03))
    b = trimesh.creation.box((0.03, 0.09, 0.015))
    b.apply_translation((0, 0.045, -0.0075))
    mesh = trimesh.boolean.union([a, b])  # an L: not convex
    assert mesh.is_watertight and not mesh.is_convex
    settings = DecompositionSettings(mcts_iterations=30, mcts_nodes=8, resolution=500)
    parts = convex_parts(ObjectGeometry(mesh), settings)
    files = list(cache_dir().glob("*.npz"))
    assert len(files) == 1 and len(parts) >= 2
    again = convex_parts(ObjectGeometry(mesh), settings)
    assert all(np.array_equal(x, y) for x, y in zip(parts, again))
    hull_volume = sum(trimesh.convex.convex_hull(p).volume for p in parts)
    assert hull_volume == pytest.approx(mesh.volume, rel=0.25)


# ---------------------------------------------------------------------- squeeze
def test_squeeze_moves_contact_points_two_millimetres_into_the_object(hand_name):
    hand, pg = _pinch_or_skip(hand_name)
    geo = ObjectGeometry(box_mesh(HALF))
    sq = squeeze_joints(hand, pg.pose, geo)
    assert sq.selected[0] > 0
    assert sq.mean_motion[0] == pytest.approx(PUSH_DISTANCE, rel=0.05)
    before = hand.forward(pg.pose)
    after = hand.forward(torch.cat([pg.pose[:, :9], sq.joints], dim=1))
    d0 = torch.as_tensor(geo.query(before.surface_points[0].double().numpy()).distance)
    d1 = torch.as_tensor(geo.query(after.surface_points[0].double().numpy()).distance)
    near = d0 < 0.005
    assert (d1[near] - d0[near]).mean() < -5e-4  # the near points went towards/into the box


def test_squeeze_leaves_a_far_hand_alone(hand_name):
    hand, pg = _pinch_or_skip(hand_name)
    far = _away(hand, pg.pose, 0.05)
    sq = squeeze_joints(hand, far, ObjectGeometry(box_mesh(HALF)))
    assert sq.selected[0] == 0
    assert torch.equal(sq.joints, far[:, 9:])


# ---------------------------------------------------------------------- protocols and results
def test_protocol_rotations():
    six = trial_rotations(get_protocol("six_directions"))
    down = np.array([0.0, 0.0, -1.0])
    for R, g in zip(six, SIX_DIRECTIONS):
        assert np.allclose(R @ g, down, atol=1e-9)
        assert np.allclose(R.T @ R, np.eye(3), atol=1e-9) and np.linalg.det(R) == pytest.approx(1.0)
    a = trial_rotations(get_protocol("lift", 4), seed=1)
    assert a.shape == (4, 3, 3)
    assert np.array_equal(a, trial_rotations(get_protocol("lift", 4), seed=1))
    assert not np.allclose(a, trial_rotations(get_protocol("lift", 4), seed=2))
    assert get_protocol("lift").trials == 10
    with pytest.raises(ValueError, match="6 trials"):
        get_protocol("six_directions", 2)
    with pytest.raises(ValueError, match="unknown protocol"):
        get_protocol("shake")


def test_wrong_pose_width_raises(simulator_name):
    hand = load_hand(HANDS[0])
    with pytest.raises(ValueError, match="shape"):
        load_simulator(simulator_name).evaluate(hand, torch.zeros(2, hand.pose_dim + 1), box_mesh(HALF))


def test_result_json_round_trip():
    r = GraspResult(
        success=True, success_rate=0.5, outcomes=[True, False], displacements=[0.001, float("inf")],
        penetration=np.float64(0.002), contacts=3, coverage=0.1, simulator="x", protocol="lift",
        extras={"a": np.array([1.0, float("nan")])},
    )
    d = json.loads(json.dumps(r.to_dict()))
    assert d["displacements"] == [0.001, None] and d["extras"]["a"] == [1.0, None]
    back = GraspResult.from_dict(d)
    assert back.outcomes == [True, False] and back.penetration == pytest.approx(0.002)
    s = summarize([r, GraspResult.failure("boom")])
    assert s["grasps"] == 2 and s["errors"] == 1 and s["success"] == 0.5
    assert s["mean_trial_rate"] == pytest.approx(0.25)
    assert math.isclose(s["penetration_mm_mean"], 2.0)


# ---------------------------------------------------------------------- command line
@pytest.fixture
def cli_registry(monkeypatch):
    import cmt_core.plugins

    monkeypatch.setattr(cmt_core.plugins, "build_registry", lambda **kw: registry())
    return registry()


@pytest.fixture
def grasp_file(tmp_path):
    from cmt_core.grasp_file import GraspSet, save_grasp_file

    name = HANDS[0]
    hand, pg = _pinch_or_skip(name)
    poses = torch.cat([pg.pose, _away(hand, pg.pose, 0.05), perturb_poses(hand, pg.pose, 6, translation=0.002, rotation=0.03, joints=0.03, seed=2)])
    box_mesh(HALF).export(tmp_path / "box.obj")
    return save_grasp_file(GraspSet.from_poses(hand, poses, object_mesh="box.obj"), tmp_path / "grasps.json")


def test_cli_simulators_json(cli_registry, capsys):
    from cmt_core.cli import main

    assert main(["simulators", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    by_name = {r["name"]: r for r in rows}
    assert {"sapien", "geometry"} <= set(by_name)
    assert by_name["sapien"]["priority"] > by_name["geometry"]["priority"]
    assert by_name["geometry"]["available"] is True
    assert sum(r["default"] for r in rows) == 1
    assert all({"why_not", "plugin"} <= set(r) for r in rows)


def test_cli_evaluate_writes_results(cli_registry, grasp_file, tmp_path, capsys):
    from cmt_core.cli import main

    out = tmp_path / "eval.json"
    rc = main(["evaluate", "--grasps", str(grasp_file), "--simulator", "geometry", "--protocol", "six_directions", "--out", str(out), "--json", "--no-progress"])
    assert rc == 0
    printed = json.loads(capsys.readouterr().out)
    written = json.loads(out.read_text())
    assert printed == written
    assert written["simulator"] == "geometry" and len(written["results"]) == 8
    assert written["results"][0]["success"] is True and written["results"][1]["success"] is False
    assert written["summary"]["grasps"] == 8 and 0 < written["summary"]["success"] < 1


def test_cli_evaluate_table_and_fallback_message(monkeypatch, grasp_file, capsys):
    import cmt_core.plugins
    import cmt_plugins.simulators.sapien_sim as sapien_plugin
    from cmt_core.cli import main

    monkeypatch.setattr(sapien_plugin, "available", lambda: (False, "pretend sapien is missing"))
    hand_plugin = registry().manager.get_plugin(registry().hand_spec(HANDS[0]).plugin)
    reg = build_registry(autoload=False, builtins=False, plugins=[hand_plugin, *_sim_modules()])
    monkeypatch.setattr(cmt_core.plugins, "build_registry", lambda **kw: reg)
    assert main(["evaluate", "--grasps", str(grasp_file), "--trials", "1", "--no-progress"]) == 0
    captured = capsys.readouterr()
    assert "falling back to simulator 'geometry'" in captured.err and "pretend sapien is missing" in captured.err
    assert "SR" in captured.out and "geometry" in captured.out


@pytest.mark.slow
def test_cli_evaluate_workers_match_one_process(cli_registry, grasp_file, tmp_path):
    from cmt_core.cli import main

    one, two = tmp_path / "one.json", tmp_path / "two.json"
    common = ["evaluate", "--grasps", str(grasp_file), "--simulator", "geometry", "--trials", "2", "--no-progress", "--chunk", "4"]
    assert main(common + ["--out", str(one)]) == 0
    assert main(common + ["--out", str(two), "--workers", "2"]) == 0
    r1 = json.loads(one.read_text())["results"]
    r2 = json.loads(two.read_text())["results"]
    assert [r["outcomes"] for r in r1] == [r["outcomes"] for r in r2]
    assert [r["penetration"] for r in r1] == pytest.approx([r["penetration"] for r in r2])
