"""End-to-end transfer: pipeline stages, files, cross-hand targets, bad input, CLI.

A tiny untrained model keeps these fast: they check the plumbing (shapes, ranges, files,
errors, determinism), not the quality of the maps; the shipped model's figures live in
``benchmarks/bench_transfer.py``.
"""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
import torch

from cmt_core.cli import main as cmt_main
from cmt_core.diffusion import CascadedTransferModel, ModelConfig
from cmt_core.diffusion.checkpoint import save_checkpoint
from cmt_core.errors import CheckpointError, CmtError, MeshError
from cmt_core.grasp_file import load_grasp_file
from cmt_core.maps import load_maps
from cmt_core.plugins import build_registry
from cmt_core.transfer import (
    STAGES,
    DeviceUnavailableError,
    TransferConfig,
    TransferError,
    TransferPipeline,
    UnknownTaskWarning,
    resolve_device,
)
from cmt_core.transfer.assets import DEMO_HANDS, template_grasp_file
from cmt_core.transfer.demo import DEMO_TASK, demo_objects

N = 256
HANDS = build_registry().hand_names()


@pytest.fixture(scope="module")
def tiny_checkpoint(tmp_path_factory):
    torch.manual_seed(0)
    return save_checkpoint(tmp_path_factory.mktemp("ckpt") / "tiny", CascadedTransferModel(ModelConfig.tiny()), step=0)


@pytest.fixture(scope="module")
def mugs(tmp_path_factory):
    return demo_objects(tmp_path_factory.mktemp("mugs"))


def small_config(**kw) -> TransferConfig:
    return TransferConfig(num_points=N, **kw).with_recovery(steps=15, restarts=1)


@pytest.fixture(scope="module")
def pipe(tiny_checkpoint):
    return TransferPipeline(checkpoint=tiny_checkpoint, config=small_config())


def test_shipped_templates_exist_and_load():
    registry = build_registry()
    for hand_name in DEMO_HANDS:
        path = template_grasp_file(hand_name)
        assert path is not None, f"no shipped template for {hand_name}"
        gs = load_grasp_file(path)
        hand = registry.load_hand(hand_name)
        poses = gs.poses(hand)  # joints by name, within limits
        assert poses.shape[0] >= 1 and torch.isfinite(poses).all()
        assert gs.object_mesh == "template_mug.ply"


@pytest.mark.parametrize("hand", HANDS)
def test_transfer_to_every_registered_hand(pipe, mugs, hand, tmp_path):
    template_mesh, target_mesh = mugs
    result = pipe.run(template_grasp_file("shadowhand"), target_mesh, DEMO_TASK, hand=hand,
                      template_object=template_mesh, num=2)
    h = result.hand
    assert h.name == hand and result.template_hand == "shadowhand"
    assert result.poses.shape == (2, h.pose_dim) and torch.isfinite(result.poses).all()
    assert result.maps["contact"].shape == (2, N)
    assert result.maps["contact"].min() >= 0 and result.maps["contact"].max() <= 1
    assert result.maps["part"].shape == (2, N) and result.maps["part"].min() >= 0 and result.maps["part"].max() < 16
    d = result.maps["direction"]
    assert d.shape == (2, N, 3) and np.allclose(np.linalg.norm(d, axis=-1), 1.0, atol=1e-4)
    assert set(result.timings) == set(STAGES) - {"simulation"} and all(v >= 0 for v in result.timings.values())
    for row in result.metrics:
        for key in ("contact_error", "penetration_mm", "coverage", "energy", "reliable_fraction"):
            assert np.isfinite(row[key]), key
        assert 0 <= row["reliable_fraction"] <= 1
    grasp_path, maps_path = result.save(tmp_path / f"mug_{hand}.json")
    gs = load_grasp_file(grasp_path)
    assert gs.hand == hand and len(gs.grasps) == 2 and gs.task == DEMO_TASK
    assert torch.allclose(gs.poses(h).double(), result.poses.double().cpu(), atol=1e-5)
    assert gs.object_path().resolve() == target_mesh.resolve()
    saved = load_maps(maps_path)
    assert saved.contact.shape == (2, N) and saved.points.shape == (N, 3)
    assert saved.info["template_contact"].shape[1] == N


def test_same_seed_same_grasps(tiny_checkpoint, mugs):
    template_mesh, target_mesh = mugs
    runs = [
        TransferPipeline(checkpoint=tiny_checkpoint, config=small_config(seed=3)).run(
            template_grasp_file("shadowhand"), target_mesh, DEMO_TASK, hand="inspire", template_object=template_mesh, num=2
        )
        for _ in range(2)
    ]
    assert np.array_equal(runs[0].maps["part"], runs[1].maps["part"])
    assert torch.allclose(runs[0].poses, runs[1].poses)


def test_batches_cover_every_sample(tiny_checkpoint, mugs):
    """num above batch_size: samples are drawn in several batches, template grasps cycle."""
    template_mesh, target_mesh = mugs
    p = TransferPipeline(checkpoint=tiny_checkpoint, config=small_config(batch_size=2))
    result = p.run(template_grasp_file("mano"), target_mesh, DEMO_TASK, template_object=template_mesh, num=5)
    k = len(load_grasp_file(template_grasp_file("mano")).grasps)
    assert result.maps["contact"].shape == (5, N)
    assert list(result.template_indices) == [i % k for i in range(5)]


def test_point_cloud_target(pipe, mugs, tmp_path):
    template_mesh, target_mesh = mugs
    import trimesh

    pts = trimesh.load(target_mesh, force="mesh").sample(3000, return_index=False)
    np.savez(tmp_path / "cloud.npz", points=pts)
    result = pipe.run(template_grasp_file("shadowhand"), tmp_path / "cloud.npz", DEMO_TASK, hand="mano",
                      template_object=template_mesh, num=1)
    assert result.poses.shape[0] == 1 and result.target.mesh is None
    with pytest.raises(TransferError, match="needs the target's mesh"):
        pipe.run(template_grasp_file("shadowhand"), tmp_path / "cloud.npz", DEMO_TASK, hand="mano",
                 template_object=template_mesh, num=1, simulate=True)


def test_too_few_target_points(pipe, mugs):
    with pytest.raises(MeshError, match="at least 256"):
        pipe.run(template_grasp_file("shadowhand"), np.random.default_rng(0).normal(size=(40, 3)) * 0.03, DEMO_TASK,
                 template_object=mugs[0], num=1)


def test_template_of_uninstalled_hand(pipe, mugs, tmp_path):
    doc = json.loads(template_grasp_file("shadowhand").read_text())
    doc["hand"] = "allegro"
    bad = tmp_path / "allegro.json"
    bad.write_text(json.dumps(doc))
    with pytest.raises(TransferError, match="allegro.*not installed.*shadowhand"):
        pipe.run(bad, mugs[1], DEMO_TASK, template_object=mugs[0], num=1)


def test_unknown_target_hand_lists_registered(pipe, mugs):
    with pytest.raises(CmtError, match="registered hands"):
        pipe.run(template_grasp_file("shadowhand"), mugs[1], DEMO_TASK, hand="no_such_hand", template_object=mugs[0])


def test_unknown_task_warns_but_runs(tiny_checkpoint, mugs):
    from cmt_core.transfer.task_match import TaskMatcher

    p = TransferPipeline(checkpoint=tiny_checkpoint, config=small_config())
    assert p.check_task("Hold the mug by its handle.").known  # catalogue text, any case
    matcher = TaskMatcher(p.model.text_encoder, ["hold the mug by its handle", "pour from the teapot"], threshold=0.9)
    assert matcher.match("pour from the teapot").similarity == 1.0
    with pytest.warns(UnknownTaskWarning, match="resembles none"):
        m = matcher.check("qwzx vbnm")
    assert not m.known and m.similarity < 0.9
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = p.run(template_grasp_file("shadowhand"), mugs[1], "qwzx vbnm", template_object=mugs[0], num=1)
    assert result.poses.shape[0] == 1


def test_missing_and_corrupt_checkpoint(tmp_path, tiny_checkpoint, mugs):
    with pytest.raises(CheckpointError, match="cmt train"):
        TransferPipeline(checkpoint=tmp_path / "nowhere").model
    import shutil

    bad = tmp_path / "bad"
    shutil.copytree(tiny_checkpoint, bad)
    weights = bad / "model.safetensors"
    weights.write_bytes(weights.read_bytes()[:100])
    with pytest.raises(CheckpointError, match="corrupt"):
        TransferPipeline(checkpoint=bad).model


def test_gpu_requested_without_one():
    if torch.cuda.is_available():
        pytest.skip("this machine has a GPU")
    with pytest.raises(DeviceUnavailableError, match="--device cpu"):
        resolve_device("cuda")
    with pytest.raises(DeviceUnavailableError):
        TransferPipeline(device="cuda:0")
    assert resolve_device("auto").type == "cpu"


def test_cli_transfer_json(tiny_checkpoint, mugs, tmp_path, capsys):
    out = tmp_path / "cli" / "mug_inspire.json"
    rc = cmt_main([
        "transfer", "--template", str(template_grasp_file("shadowhand")), "--template-object", str(mugs[0]),
        "--object", str(mugs[1]), "--task", DEMO_TASK, "--hand", "inspire", "--num", "2", "--points", str(N),
        "--recovery-steps", "10", "--restarts", "1", "--checkpoint", str(tiny_checkpoint), "--out", str(out),
        "--simulate", "--simulator", "geometry", "--trials", "2", "--json", "--no-progress",
    ])
    assert rc == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["hand"] == "inspire" and summary["grasps"] == 2 and summary["simulator"] == "geometry"
    assert summary["simulation"]["grasps"] == 2
    gs = load_grasp_file(out)
    assert all("sim_success" in g.metrics for g in gs.grasps)
    assert (tmp_path / "cli" / "mug_inspire.maps.npz").is_file()
    # ok: the simulator's verdict and penetration <= 5 mm; the map's contact mass beside the error
    for g in gs.grasps:
        m = g.metrics
        assert m["ok"] == (m["sim_success"] and m["penetration_mm"] <= 5.0)
        assert 0.0 <= m["contact_mass"] <= 1.0 and m["contact_parts"] >= 0
    assert summary["ok"] == sum(g.metrics["ok"] for g in gs.grasps)
    maps = load_maps(tmp_path / "cli" / "mug_inspire.maps.npz")
    assert summary["contact_mass"] == pytest.approx(float(maps["contact"].mean()), abs=1e-5)


def test_cli_transfer_simulate_gives_the_simulator_the_targets_convex_pieces(tiny_checkpoint, mugs, tmp_path,
                                                                             monkeypatch, capsys):
    """A target OBJ of convex bodies reaches the simulator with its pieces, moved into the
    frame the grasps are simulated in (the template's, after alignment)."""
    import trimesh

    import cmt_core.sim.parallel as parallel
    from cmt_core.sim.object_geometry import PIECES_KEY
    from cmt_core.sim.object_mesh import write_obj_bodies

    bodies = [trimesh.creation.box((0.06, 0.06, 0.09)), trimesh.creation.box((0.02, 0.05, 0.05))]
    bodies[1].apply_translation((0.04, 0.0, 0.0))  # a handle-like block beside the body
    target = write_obj_bodies(tmp_path / "blocks.obj", bodies)
    seen = []
    original = parallel.evaluate_parallel

    def spy(registry, job, poses, mesh, **kw):
        seen.append(mesh)
        return original(registry, job, poses, mesh, **kw)

    monkeypatch.setattr(parallel, "evaluate_parallel", spy)
    out = tmp_path / "blocks.json"
    rc = cmt_main([
        "transfer", "--template", str(template_grasp_file("shadowhand")), "--template-object", str(mugs[0]),
        "--object", str(target), "--scale", "2", "--task", DEMO_TASK, "--num", "1", "--points", str(N),
        "--recovery-steps", "5", "--restarts", "1", "--samples", "1", "--sampler-steps", "2", "--checkpoint",
        str(tiny_checkpoint), "--out", str(out), "--simulate", "--simulator", "geometry", "--trials", "1",
        "--json", "--no-progress",
    ])
    assert rc == 0, capsys.readouterr().err
    (mesh,) = seen
    pieces = mesh.metadata[PIECES_KEY]
    assert len(pieces) == 2 and [len(p) for p in pieces] == [8, 8]
    # scaled with the target and moved with it: the pieces span exactly the simulated mesh
    together = np.concatenate(pieces)
    assert together.min(0) == pytest.approx(mesh.vertices.min(0), abs=1e-9)
    assert together.max(0) == pytest.approx(mesh.vertices.max(0), abs=1e-9)
    from scipy.spatial.distance import pdist

    given = np.concatenate([b.vertices for b in bodies]) * 2
    assert pdist(together).max() == pytest.approx(pdist(given).max(), abs=1e-9)


def _summary(simulated: bool) -> dict:
    s = {"hand": "inspire", "template_hand": "shadowhand", "grasps": 8, "ok": 3, "contact_error": 0.03,
         "contact_mass": 0.0, "penetration_mm": 1.5, "coverage": 0.1, "seconds_per_grasp": 2.0}
    if simulated:
        s.update(simulator="geometry", simulation={"success": 0.25})
    return s


def test_summary_row_leads_with_sr_when_simulated_and_shows_map_mass():
    from cmt_core.transfer import summary_row

    row = summary_row(_summary(True))
    assert list(row)[0] == "SR" and row["SR"] == "0.25" and row["simulator"] == "geometry"
    assert list(row)[1] == "95% CI" and row["95% CI"] == "[0.07, 0.59]"  # 2 of 8, Wilson
    keys = list(row)
    assert keys.index("map mass") == keys.index("contact err") + 1 and row["map mass"] == "0.000"
    plain = summary_row(_summary(False))
    assert list(plain)[0] == "hand" and plain["SR"] == "-" and plain["95% CI"] == "-"


def test_cli_transfer_missing_checkpoint_says_how(mugs, tmp_path, capsys):
    rc = cmt_main([
        "transfer", "--template", str(template_grasp_file("shadowhand")), "--object", str(mugs[1]),
        "--task", DEMO_TASK, "--checkpoint", str(tmp_path / "none"), "--out", str(tmp_path / "x.json"),
    ])
    assert rc == 1
    assert "cmt train" in capsys.readouterr().err
    assert not (tmp_path / "x.json").exists()


def test_demo_writes_grasps_and_pictures(tiny_checkpoint, tmp_path):
    from cmt_core.transfer.demo import run_demo

    demo = run_demo("gripper3" if "gripper3" in HANDS else "inspire", tmp_path / "demo", num=2, checkpoint=tiny_checkpoint,
                    config=small_config(), simulate=True, simulator="geometry", progress=False)
    s = demo.result.summary()
    assert s["grasps"] == 2 and s["simulation"]["grasps"] == 2
    assert s["template_hand"] == ("shadowhand" if s["hand"] == "gripper3" else s["hand"])
    pngs = [p for p in demo.files["pictures"] if p.endswith(".png")]
    assert len(pngs) >= 2 and any(p.endswith(".html") for p in demo.files["pictures"])
    import matplotlib.image as mpimg

    for p in pngs:
        img = mpimg.imread(p)
        assert img.ndim == 3 and img.shape[0] > 100 and img[..., :3].std() > 0.02  # not blank
    html = open([p for p in demo.files["pictures"] if p.endswith(".html")][0]).read()
    assert "http://" not in html and "https://" not in html


def test_cli_demo_passes_its_recovery_and_selection_options(monkeypatch, tmp_path):
    """``cmt demo --pair-candidates N --selection R`` reach the demo's config; without them
    the demo keeps its defaults (no config given)."""
    import cmt_core.transfer.demo as demo_module

    seen = []

    class Stop(Exception):
        pass

    def fake_run_demo(hand, out, **kw):
        seen.append(kw["config"])
        raise Stop

    monkeypatch.setattr(demo_module, "run_demo", fake_run_demo)
    for args in (["--pair-candidates", "512"], ["--selection", "physics"], []):
        with pytest.raises(Stop):
            cmt_main(["demo", "--hand", "mano", "--no-simulate", "--out", str(tmp_path / "d"), *args])
    assert seen[0].recovery.pair_candidates == 512 and seen[0].selection == "learned"
    assert seen[1].recovery.pair_candidates == 0 and seen[1].selection == "physics"
    assert seen[2] is None


def test_cli_demo_unknown_hand(capsys, tmp_path):
    rc = cmt_main(["demo", "--hand", "allegro", "--out", str(tmp_path / "d")])
    assert rc == 1
    err = capsys.readouterr().err
    assert "allegro" in err and "shadowhand" in err


def test_maps_keep_one_type_from_sampling_to_the_result(pipe, mugs):
    """Template maps, sampled maps and the result's maps are ObjectMaps; the sampled rows are
    conditioned on the template grasps they name, and the numpy views match them."""
    from cmt_core.maps import ObjectMaps
    from cmt_core.objects.cloud import ObjectCloud

    template_mesh, target_mesh = mugs
    grasps = load_grasp_file(template_grasp_file("mano"))
    tcloud = pipe.load_object(template_mesh, what="template")
    target = pipe.load_object(target_mesh)
    assert isinstance(tcloud, ObjectCloud)
    tmaps = pipe.template_maps(grasps, tcloud)
    assert isinstance(tmaps, ObjectMaps) and tmaps.batch_size == len(grasps.grasps) and tmaps.has_parts
    indices = torch.arange(3) % tmaps.batch_size
    sampled = pipe.sample_maps(tcloud, tmaps, target, DEMO_TASK, indices, torch.Generator().manual_seed(0))
    assert isinstance(sampled, ObjectMaps) and sampled.batch_size == 3 and sampled.num_points == N
    assert sampled.part.dtype == torch.long and torch.allclose(sampled.direction.norm(dim=-1), torch.ones(3, N), atol=1e-4)
    assert sampled.part_probs.shape == (3, N, 16), "the part probabilities travel beside the maps"
    again = pipe.sample_maps(tcloud, tmaps, target, DEMO_TASK, indices, torch.Generator().manual_seed(0))
    assert torch.equal(again.part, sampled.part) and torch.equal(again.contact, sampled.contact)

    result = pipe.run(grasps, target_mesh, DEMO_TASK, template_object=template_mesh, num=3, align="none")
    assert isinstance(result.target_maps, ObjectMaps) and isinstance(result.template_grasp_maps, ObjectMaps)
    for name, array in result.maps.items():
        assert np.array_equal(array, getattr(result.target_maps, name).numpy()), name
    assert np.array_equal(result.template_maps["part"], tmaps.part.cpu().numpy())


def test_each_grasp_is_the_best_of_its_candidates(tiny_checkpoint, mugs):
    """K = samples × restarts candidates per returned grasp, ranked by the selection rule; the
    grasp file records the budget, the chosen candidate's score and how it was recovered."""
    from cmt_core.recovery.score import candidate_features, selection_score

    template_mesh, target_mesh = mugs
    cfg = TransferConfig(num_points=N, samples_per_grasp=2).with_recovery(steps=10, restarts=2)
    assert cfg.candidates_per_grasp == 4
    pipe = TransferPipeline(checkpoint=tiny_checkpoint, config=cfg)
    result = pipe.run(template_grasp_file("shadowhand"), target_mesh, DEMO_TASK, template_object=template_mesh, num=3,
                      align="none")
    assert result.poses.shape[0] == 3
    assert result.settings["candidates_per_grasp"] == 4
    assert result.settings["selection"] == "learned" and result.settings["selection_rule"] == "learned"
    assert result.settings["recovery_pair_candidates"] == cfg.recovery.pair_candidates == 0
    for row in result.metrics:
        assert row["candidates"] == 4 and row["init"] in ("part_centres", "contact", "given")
        assert isinstance(row["contact_only"], bool) and np.isfinite(row["selection_score"])
        assert row["ok"] == (row["max_penetration_mm"] <= cfg.max_penetration_mm and row["contact_parts"] >= 2)
    # the chosen pose scores no worse than the best-by-energy restart would
    target = pipe.load_object(target_mesh)
    sdf = target.sdf("grid", resolution=cfg.sdf_resolution)
    feats = candidate_features(result.hand, result.poses, target.points, target.normals, sdf)
    energy = torch.tensor([row["energy"] for row in result.metrics])
    assert torch.allclose(selection_score(feats, energy, rule="learned", hand="shadowhand"),
                          torch.tensor([r["selection_score"] for r in result.metrics]), rtol=1e-4, atol=1e-4)
    # the chosen candidate is the best of its grasp's K by that score
    ranked = result.ranking
    assert ranked.rule == "learned" and ranked.scores.shape == (3, 4)
    assert torch.allclose(ranked.scores.min(1).values.double(),
                          torch.tensor([r["selection_score"] for r in result.metrics]).double(), rtol=1e-4, atol=1e-4)
    paper = TransferConfig.paper(num_points=N)
    assert paper.candidates_per_grasp == 2 and paper.selection == "energy" and paper.recovery.energy == "paper"
    with pytest.raises(ValueError, match="samples_per_grasp"):
        TransferConfig(samples_per_grasp=0)
    with pytest.raises(ValueError, match="selection"):
        TransferConfig(selection="luck")


def test_run_takes_a_request_and_its_loose_form_alike(pipe, mugs):
    """``run(TransferRequest(...))`` and ``run(template, target, task, ...)`` are one composition
    of the stages: the same seed gives the same grasps, and every row is scored by
    ``score_grasps`` under the configured thresholds."""
    from dataclasses import replace as dc_replace

    from cmt_core.transfer import TransferRequest
    from cmt_core.transfer.scoring import Thresholds, score_grasps

    template_mesh, target_mesh = mugs
    request = TransferRequest(template_grasp_file("shadowhand"), target_mesh, DEMO_TASK, template_object=template_mesh,
                              num=2, align="none")
    a = pipe.run(request)
    b = pipe.run(template_grasp_file("shadowhand"), target_mesh, DEMO_TASK, template_object=template_mesh, num=2,
                 align="none")
    assert torch.equal(a.poses, b.poses) and a.metrics == b.metrics
    target = pipe.load_object(target_mesh)
    rows = score_grasps(a.hand, a.poses, target.points, target.normals, target.sdf("grid", resolution=64),
                        a.target_maps.contact)
    for got, want in zip(rows, a.metrics):
        for key in ("penetration_mm", "contact_error", "contact_parts", "contact_mass", "ok"):
            assert got[key] == pytest.approx(want[key]), key
    strict = Thresholds(max_penetration_mm=-1.0)
    assert not any(r["ok"] for r in score_grasps(a.hand, a.poses, target.points, target.normals,
                                                  target.sdf("grid", resolution=64), thresholds=strict))
    old = pipe.config
    try:
        pipe.config = dc_replace(old, max_penetration_mm=-1.0)
        assert not any(m["ok"] for m in pipe.run(dc_replace(request, num=1)).metrics), "the pipeline's own thresholds"
    finally:
        pipe.config = old
    with pytest.raises(TransferError, match="task text is empty"):
        pipe.run(dc_replace(request, task="  "))


def test_recovery_steps_have_one_name_and_the_older_flag_still_reads(capsys):
    """--recovery-steps is the recovery's steps on cmt transfer and cmt recover (the config's
    sampler steps are sampler_steps); --steps, its older name, gives the same with a note."""
    from cmt_core.cli import build_parser

    parser = build_parser()
    base = ["--template", "t.json", "--object", "o.ply", "--task", "x", "--out", "o.json"]
    new = parser.parse_args(["transfer", *base, "--recovery-steps", "7"])
    old = parser.parse_args(["transfer", *base, "--steps", "7"])
    assert new.recovery_steps == old.recovery_steps == 7 and parser.parse_args(["transfer", *base]).recovery_steps == 200
    assert "older name of --recovery-steps" in capsys.readouterr().err
    rec = parser.parse_args(["recover", "--maps", "m.npz", "--object", "o.ply", "--hand", "inspire", "--out", "o.json",
                             "--steps", "9"])
    assert rec.recovery_steps == 9
    assert TransferConfig(steps=12).sampler_steps == 12 == TransferConfig(sampler_steps=12).steps
    with pytest.raises(ValueError, match="not both"):
        TransferConfig(steps=3, sampler_steps=4)


def test_the_number_of_grasps_is_the_requests(pipe, mugs, recwarn):
    """``num`` belongs to the request: it wins over the deprecated ``TransferConfig.num``,
    which is read (with a DeprecationWarning naming the request) only when the request gives
    none; neither given: DEFAULT_NUM. A count below one is refused, 0 included."""
    from dataclasses import replace as dc_replace

    from cmt_core.transfer import TransferRequest
    from cmt_core.transfer.request import DEFAULT_NUM

    template_mesh, target_mesh = mugs
    request = TransferRequest(template_grasp_file("shadowhand"), target_mesh, DEMO_TASK, template_object=template_mesh,
                              align="none")
    assert TransferConfig().num is None and not [w for w in recwarn if w.category is DeprecationWarning]
    assert request.check() == DEFAULT_NUM == 8
    assert request.check(3) == 3 and dc_replace(request, num=2).check(3) == 2 == dc_replace(request, num=2).check()
    for bad in (0, -1):
        with pytest.raises(TransferError, match="at least 1"):
            dc_replace(request, num=bad).check(3)
    with pytest.warns(DeprecationWarning, match="pass num on the request") as caught:
        old = small_config(num=3)  # built, then copied by replace() in with_recovery
    assert {w.filename for w in caught} == {__file__}, "the warnings name the caller's line, not dataclasses'"
    with pytest.raises(ValueError, match="at least 1"):
        TransferConfig(num=0)
    saved = pipe.config
    try:
        pipe.config = old
        assert pipe.run(request).poses.shape[0] == 3, "the config's num when the request gives none"
        assert pipe.run(dc_replace(request, num=1)).poses.shape[0] == 1, "the request's num wins"
    finally:
        pipe.config = saved
