"""Analytical grasp synthesis: the energy's terms, task-part constraints, simulator acceptance.

Tiny configurations only (the machine is shared): one representative hand for the
end-to-end tests, every registered hand for the cheap energy contract.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from cmt_core.errors import CmtError
from cmt_core.synthesis import (
    GraspSynthesis,
    SynthesisConfig,
    SynthesisError,
    TaskRegion,
    contact_candidates,
    force_closure,
    self_collision_for,
)
from cmt_core.synthesis.energy import huber


def _registry():
    from cmt_core import build_registry

    try:
        return build_registry()
    except CmtError as exc:  # a half-installed plugin elsewhere must not hide these tests
        pytest.skip(f"the plugin registry cannot be built: {exc}", allow_module_level=True)


REGISTRY = _registry()
HANDS = REGISTRY.hand_names()


def representative_hand_name() -> str:
    """The most dexterous registered hand: the most canonical parts, then the most joints."""
    if not HANDS:
        pytest.skip("no hand is registered")
    from cmt_core.testing import load_registered_hand

    def key(n):
        h = load_registered_hand(n)
        return (-len(h.parts_present), -h.num_joints, n)

    return sorted(HANDS, key=key)[0]


@pytest.fixture(scope="module")
def hand():
    from cmt_core.testing import load_registered_hand

    torch.set_num_threads(1)
    return load_registered_hand(representative_hand_name())


@pytest.fixture(scope="module")
def hammer():
    from cmt_core.data.categories import generate

    return generate("hammer", 0)


@pytest.fixture(scope="module")
def bottle():
    """A cylinder bottle: its body (the task's part) borders the base and the cap."""
    from cmt_core.data.categories import generate

    return generate("cylinder_bottle", 0)


# ----------------------------------------------------------------------------- pure terms
def test_force_closure_zero_for_opposing_and_n_for_one_sided_contacts():
    centre = torch.zeros(3)
    x = torch.tensor([[[0.03, 0, 0], [-0.03, 0, 0], [0, 0.03, 0], [0, -0.03, 0]]])
    inward = -x / 0.03
    assert float(force_closure(x, inward, centre, 0.05)) < 1e-5
    same = torch.tensor([[[1.0, 0, 0]] * 4])
    assert float(force_closure(x, same, centre, 0.05)) == pytest.approx(4.0, abs=1e-4)


def test_huber_is_quadratic_near_zero_and_linear_beyond():
    d = torch.tensor([0.0, 0.0005, 0.01], requires_grad=True)
    v = huber(d, 0.001)
    v.sum().backward()
    assert v[0] == 0 and float(d.grad[0]) == 0  # no gradient at the optimum
    assert float(v[1].detach()) == pytest.approx(0.0005**2 / 0.002)
    assert float(d.grad[2]) == pytest.approx(1.0)


def test_task_region_errors_name_the_parts(hammer):
    with pytest.raises(SynthesisError, match="no part"):
        TaskRegion.from_labelled_mesh(hammer, ["spout"])
    region = TaskRegion.from_labelled_mesh(hammer, ["grip"], n=1024)
    labels = np.asarray(hammer.part_names)[region.labels.numpy()]
    assert region.allowed.any() and not region.allowed.all()
    assert set(labels[region.allowed.numpy()]) == {"grip"}


# ----------------------------------------------------------------------------- every hand
@pytest.fixture(params=[pytest.param(n, id=n) for n in HANDS])
def any_hand(request):
    from cmt_core.testing import load_registered_hand

    return load_registered_hand(request.param)


def test_energy_terms_finite_with_gradients_for_every_hand(any_hand):
    """A few steps on a small box: every term finite, the total decreases, joints stay in limits."""
    import trimesh

    from cmt_core.objects.cloud import ObjectCloud

    torch.set_num_threads(1)
    obj = ObjectCloud.from_mesh(trimesh.creation.box((0.05, 0.06, 0.08)), 256)
    cfg = SynthesisConfig(steps=8, restarts=3, max_rounds=1, object_points=256, hand_points=64, self_points=64,
                          region_points=256, grid_resolution=24)
    synth = GraspSynthesis(any_hand, obj, None, cfg)
    g = torch.Generator().manual_seed(0)
    from cmt_core.synthesis.contacts import initial_contacts

    p0 = synth.initial_poses(3, g)
    c0 = initial_contacts(any_hand, synth.candidates, 3, cfg.contacts, g)
    terms0, _ = synth.energy(p0, c0)
    for name, value in terms0.as_dict().items():
        assert torch.isfinite(value).all(), name
    p, c = synth.optimise(p0, c0, 8, g)
    terms, _ = synth.energy(p, c)
    assert float(terms.total.mean()) < float(terms0.total.mean())
    lo, hi = any_hand.joint_limits
    assert ((p[:, 9:] >= lo - 1e-6) & (p[:, 9:] <= hi + 1e-6)).all()


def test_self_collision_by_capability(any_hand):
    """Hands with per-link primitives get the term (zero at the open pose); others skip it."""
    sc = self_collision_for(any_hand)
    if sc is None:
        pytest.skip(f"{any_hand.name} has no per-link collision primitives")
    state = any_hand.forward(any_hand.make_pose(batch_size=1))
    assert float(sc.max_depth(state)) < 1e-3, "the open pose does not collide with itself"


def test_hand_without_fingertip_parts_is_refused(hand):
    saved = hand.surface_parts
    try:
        hand.surface_parts = torch.zeros_like(saved)  # every point on the palm
        with pytest.raises(SynthesisError, match="distal or middle"):
            contact_candidates(hand)
    finally:
        hand.surface_parts = saved


def test_two_phalanx_fingers_touch_with_their_proximal_part():
    """A finger without a middle part (a Barrett finger) offers its proximal part as the
    second-last phalanx; a finger with one keeps its proximal part out."""
    from cmt_core.parts import PART_IDS
    from cmt_core.synthesis.contacts import contact_parts

    present = [PART_IDS[n] for n in ("palm", "index_proximal", "index_distal", "thumb_proximal", "thumb_middle",
                                     "thumb_distal")]
    parts = set(contact_parts("distal_middle", present))
    assert PART_IDS["index_proximal"] in parts and PART_IDS["thumb_proximal"] not in parts
    assert {PART_IDS["index_distal"], PART_IDS["thumb_middle"], PART_IDS["thumb_distal"]} <= parts
    assert PART_IDS["index_proximal"] not in contact_parts("distal_middle"), "without the hand's parts: as before"
    with pytest.raises(ValueError, match="settle_steps"):
        SynthesisConfig(settle_steps=-1)


# ----------------------------------------------------------------------------- end to end
@pytest.fixture(scope="module")
def task_run(hand, bottle):
    """One tiny synthesis run for a bottle's body, on the geometric filters alone."""
    from cmt_core.objects.cloud import ObjectCloud

    obj = ObjectCloud.from_mesh(bottle.mesh, 1024)
    region = TaskRegion.from_labelled_mesh(bottle, ["body"], n=2048)
    cfg = SynthesisConfig(steps=120, restarts=12, max_rounds=1, trials=3)
    synth = GraspSynthesis(hand, obj, region, cfg, simulator=None)
    return synth, synth.run(12, seed=0)


def test_task_grasps_touch_only_the_task_parts(hand, bottle, task_run):
    """Contact map of every kept grasp, on a fresh cloud labelled by the mesh's faces."""
    import trimesh

    from cmt_core.maps import maps_from_hand
    from cmt_core.objects.cloud import ObjectCloud

    synth, result = task_run
    assert result.attempted == 12
    assert result.poses.shape[0] >= 3, f"fewer than 3 of 12 grasps pass the filters: {result.summary()}"
    cloud = ObjectCloud.from_mesh(bottle.mesh, 2048, seed=5)
    _, _, tri = trimesh.proximity.closest_point(bottle.mesh, cloud.points.numpy())
    labels = np.asarray(bottle.part_names)[bottle.face_labels[tri]]
    with torch.no_grad():
        maps = maps_from_hand(hand, hand.forward(result.poses.to(hand.dtype)), cloud.points, cloud.normals)
    for i, c in enumerate(maps.contact.numpy()):
        touched = set(labels[c >= 0.5])
        assert touched, f"grasp {i} touches nothing"
        assert touched <= {"body"}, f"grasp {i} touches {touched}"
        share = c[labels == "body"].sum() / c.sum()
        assert share > 0.85, f"grasp {i}: only {share:.0%} of its contact is on the body"
    for m in result.metrics:
        assert m["task_parts"] == ["body"] and m["penetration_mm"] <= 4.0


def test_simulator_accepts_a_stated_share(hand, task_run):
    """The registered default simulator accepts at least 1 in 12 attempts (stated share).

    Measured on this config: the geometry backend accepts about half of the filtered grasps,
    SAPIEN (stricter: PhysX drives must lift the object) about one in seven."""
    if not REGISTRY.simulator_names():
        pytest.skip("no simulator is registered (install the simulator plugins / cmt[sim]); nothing to validate with")
    synth, result = task_run
    sim = REGISTRY.load_simulator()
    verdicts = sim.evaluate(hand, result.poses.to(hand.dtype), synth.obj.mesh, protocol="lift", seed=0, trials=3)
    assert all(v.error is None for v in verdicts), [v.error for v in verdicts if v.error]
    accepted = sum(v.success for v in verdicts)
    assert accepted / result.attempted >= 1 / 12, (
        f"{sim.name} accepted {accepted} of {len(verdicts)} filtered grasps ({result.attempted} attempts)"
    )


def test_grasp_file_round_trip(hand, task_run, tmp_path):
    from cmt_core.grasp_file import load_grasp_file, save_grasp_file

    _, result = task_run
    path = save_grasp_file(result.to_grasp_set(hand, object_mesh="hammer.ply", task="hold the grip"), tmp_path / "g.json")
    gs = load_grasp_file(path)
    assert gs.extra["synthesis"]["attempted"] == result.attempted
    assert torch.allclose(gs.poses(hand), result.poses.to(hand.dtype), atol=1e-5)
    assert "penetration_mm" in gs.grasps[0].metrics


def test_cli_refuses_bad_input(tmp_path, hammer):
    """Unknown task, a part the object lacks, a mesh in millimetres: exit 1, nothing written."""
    from cmt_core.cli import main

    mesh = tmp_path / "hammer.ply"
    hammer.save(mesh)
    out = tmp_path / "g.json"
    hand = representative_hand_name()
    assert main(["synthesize", "--hand", hand, "--object", str(mesh), "--task", "fly a kite", "--out", str(out), "--simulator", "none"]) == 1
    assert main(["synthesize", "--hand", hand, "--object", str(mesh), "--parts", "spout", "--out", str(out), "--simulator", "none"]) == 1
    big = hammer.mesh.copy()
    big.apply_scale(1000.0)  # millimetres
    big.export(tmp_path / "mm.stl")
    assert main(["synthesize", "--hand", hand, "--object", str(tmp_path / "mm.stl"), "--out", str(out), "--simulator", "none"]) == 1
    assert not out.exists(), "nothing is written on bad input"


# ----------------------------------------------------------------------------- task-aware synthesis
@pytest.fixture(scope="module")
def hammer_file(hammer, tmp_path_factory):
    """The hammer saved with its label sidecar, as a user would pass it."""
    from cmt_core.data.user_meshes import load_user_object

    path = tmp_path_factory.mktemp("hammer") / "hammer.ply"
    hammer.save(path)
    return load_user_object(path)


def test_resolve_task_by_text_name_or_parts(hammer_file):
    from cmt_core.data.tasks import tasks_for
    from cmt_core.data.task_synthesis import resolve_task

    task = next(t for t in tasks_for("hammer") if t.name == "hammer_nail")
    for spelling in (task.texts[0], task.name, task.key, task):
        choice = resolve_task(hammer_file, spelling)
        assert choice.task == task and choice.parts == tuple(task.parts) and choice.approach == task.approach
    assert resolve_task(hammer_file, task, approach="-z").approach == "-z"
    assert resolve_task(hammer_file, parts=["head"]).parts == ("head",)
    assert resolve_task(hammer_file).parts is None


def test_resolve_task_refuses_what_the_object_lacks(hammer_file, hammer, tmp_path):
    from cmt_core.data.tasks import UnknownTaskError
    from cmt_core.data.user_meshes import load_user_object
    from cmt_core.errors import MeshError
    from cmt_core.data.task_synthesis import resolve_task

    with pytest.raises(UnknownTaskError):
        resolve_task(hammer_file, "fly a kite")
    with pytest.raises(SynthesisError, match=r"no part\(s\) \['spout'\]"):
        resolve_task(hammer_file, parts=["spout"])
    with pytest.raises(SynthesisError, match="not both"):
        resolve_task(hammer_file, "hammer_nail", parts=["grip"])
    hammer.mesh.export(tmp_path / "bare.stl")  # no label sidecar
    with pytest.raises(MeshError, match="no part labels"):
        resolve_task(load_user_object(tmp_path / "bare.stl", category="hammer"), "hammer_nail")


def test_synthesize_for_task_is_synthesis_on_the_task_region(hand, hammer_file):
    """The function's grasp set holds what GraspSynthesis finds on the task's region."""
    from cmt_core.objects.cloud import ObjectCloud
    from cmt_core.data.task_synthesis import synthesize_for_task

    cfg = SynthesisConfig(steps=10, restarts=3, max_rounds=1, region_points=1024)
    cloud = ObjectCloud.from_mesh(hammer_file.load_mesh(), 512, seed=0)
    gs = synthesize_for_task(hand, hammer_file, "hammer_nail", num=3, config=cfg, cloud=cloud, seed=1)
    region = TaskRegion.from_labelled_mesh(hammer_file.labelled_mesh(), ["grip"], n=cfg.region_points, seed=0)
    direct = GraspSynthesis(hand, cloud, region, cfg).run(3, seed=1)
    assert gs.hand == hand.name and gs.object_mesh == str(hammer_file.path)
    assert gs.task == "hold the hammer by the end of the handle to drive a nail"
    assert gs.extra["task_parts"] == ["grip"]
    assert gs.extra["synthesis"] == direct.summary() and gs.extra["synthesis"]["attempted"] == 3
    assert len(gs.grasps) == direct.poses.shape[0]
    if gs.grasps:
        assert torch.allclose(gs.poses(hand), direct.poses.to(hand.dtype), atol=1e-5)
    with pytest.raises(SynthesisError, match="at least 1"):
        synthesize_for_task(hand, hammer_file, "hammer_nail", num=0)
