"""The benchmark harness (``cmt bench``): a micro profile end to end, resume, shards, CIs."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import pytest

from cmt_core.bench import (
    BenchOptions, BenchProfile, TransferSettings, align_clouds, bootstrap_mean_interval, plan_cells, run_bench,
    shard_cells, wilson_interval,
)
from cmt_core.bench.runner import BenchData, load_records
from cmt_core.data.dataset import DatasetProfile
from cmt_core.synthesis.config import SynthesisConfig

HAND = "shadowhand"


def micro_profile() -> BenchProfile:
    """1 seen category, 1 task, 1 novel target, 1 grasp, 1 hand; seconds per cell."""
    synth = SynthesisConfig(steps=60, restarts=6, max_rounds=1, trials=3, object_points=512, hand_points=128,
                            self_points=96, region_points=1024, grid_resolution=32)
    data = DatasetProfile(name="bench-micro", categories=("cylinder_bottle",), targets=1, tasks=1, grasps=1,
                          num_points=512, synthesis=synth, refine_steps=60, refine_copies=4)
    return BenchProfile(
        name="quick", seen=("cylinder_bottle",), unseen=(), tasks=1, targets=1, grasps=1, hands=(HAND,), cross_hands=(),
        cross_objects=0, real_objects=0, lift_trials=2, protocols=("lift", "six_directions"), data=data,
        analytical=replace(synth, steps=20, restarts=2),
        transfer=TransferSettings(sampler_steps=3, recovery_steps=10, recovery_restarts=1, num_points=256),
        eval_points=512, bootstrap=200,
    )


@pytest.fixture(scope="module")
def tiny_checkpoint(tmp_path_factory) -> Path:
    from cmt_core.diffusion import CascadedTransferModel, ModelConfig
    from cmt_core.diffusion.checkpoint import save_checkpoint

    path = tmp_path_factory.mktemp("bench_ckpt") / "ckpt"
    save_checkpoint(path, CascadedTransferModel(ModelConfig.tiny()), step=0)
    return path


@pytest.fixture(scope="module")
def micro_run(tmp_path_factory, tiny_checkpoint):
    out = tmp_path_factory.mktemp("bench_out")
    opts = BenchOptions(out=out, hands=(HAND,), data=out / "data", checkpoint=str(tiny_checkpoint),
                        ablations=out / "no_ablations_here", simulator="geometry", command="pytest micro", progress=False)
    profile = micro_profile()
    first = run_bench(profile, opts)
    return profile, opts, first


def test_micro_run_writes_every_table(micro_run):
    profile, opts, first = micro_run
    report = Path(first["report"]).read_text()
    for header in ("Table 1 (shadowhand)", "Table 2 (shadowhand): task-oriented grasping, seen categories",
                   "Table 2 (shadowhand): task-oriented grasping, unseen categories", "Table 3 (shadowhand)",
                   "Cross-embodiment", "Real objects (shadowhand)", "## Provenance"):
        assert header in report
    for what in ("torch ", "sapien ", "CPUs", "seeds:", "command: `pytest micro`"):
        assert what in report
    assert first["complete"] and first["ran"] == first["planned"] > 0
    recs = load_records(opts.out)
    assert {r["cell"]["method"] for r in recs} == {"analytical", "nn_transfer", "ours_contact", "ours"}
    ok = [r for r in recs if r["status"] == "ok"]
    assert ok, [r.get("reason") for r in recs]
    for r in ok:
        assert len(r["grasps"]) == profile.grasps and r["seconds_per_grasp"] > 0
        g = r["grasps"][0]
        assert g["penetration_mm"] >= 0 and 0 <= g["coverage"] <= 1
        assert isinstance(g["lift_success"], bool) and isinstance(g["six_directions_success"], bool)
    assert any("contact_error" in r["grasps"][0] for r in ok)  # against the ground truth
    assert (opts.out / "tables.json").is_file()


def test_missing_ablation_says_not_trained_with_command(micro_run):
    _, opts, first = micro_run
    report = Path(first["report"]).read_text()
    row = next(line for line in report.splitlines() if line.startswith("| w/o A_a"))
    assert "not trained" in row and "cmt train" in row and "configs/ablation_no_aa.toml" in row
    assert "| w/o robust filter |" in report  # needs no retraining: it ran
    nf = next(line for line in report.splitlines() if line.startswith("| w/o robust filter"))
    assert "not trained" not in nf
    for name in ("no_aa", "no_ae", "cascade_independent", "cascade_unified", "no_text"):
        assert (Path(__file__).parent.parent / "configs" / f"ablation_{name}.toml").is_file()
    from cmt_core.bench import ABLATIONS

    paper = next(a for a in ABLATIONS if a.name == "paper")
    assert paper.needs_training and (Path(__file__).parent.parent / paper.config_file).is_file()
    assert "| paper's design" in report


def test_rerun_resumes_without_work(micro_run):
    profile, opts, first = micro_run
    again = run_bench(profile, opts)
    assert again["ran"] == 0 and again["skipped_existing"] == first["planned"]


def test_shards_cover_every_cell_once(micro_run):
    from cmt_core.plugins import build_registry

    profile, opts, _ = micro_run
    big = replace(profile, seen=("cylinder_bottle", "mug", "hammer"), unseen=("bowl",), targets=2)
    cells = plan_cells(big, opts, BenchData(opts.out / "plan_only", big, build_registry()))
    keys = [c.key for c in cells]
    assert len(keys) == len(set(keys)) > 10
    for n in (1, 2, 3, 7):
        got = [c.key for k in range(n) for c in shard_cells(cells, (k, n))]
        assert sorted(got) == sorted(keys) and len(got) == len(keys)


def test_wilson_interval_is_sane():
    lo, hi = wilson_interval(0, 5)
    assert lo == 0.0 and 0.3 < hi < 0.6  # 0/5 is not certainty
    lo, hi = wilson_interval(5, 5)
    assert hi == 1.0 and 0.4 < lo < 0.7
    lo, hi = wilson_interval(50, 100)
    assert lo < 0.5 < hi and hi - lo == pytest.approx(0.19, abs=0.01)
    assert wilson_interval(0, 0) == (0.0, 1.0)
    # narrower with more samples
    assert (lambda a, b: a[1] - a[0] > b[1] - b[0])(wilson_interval(3, 10), wilson_interval(30, 100))


def test_bootstrap_interval_contains_mean():
    m, lo, hi = bootstrap_mean_interval([1.0, 2.0, 3.0, 4.0], seed=0)
    assert m == 2.5 and 1.0 <= lo < m < hi <= 4.0
    assert bootstrap_mean_interval([7.0]) == (7.0, 7.0, 7.0)
    assert bootstrap_mean_interval([]) is None
    assert bootstrap_mean_interval([1.0, 2.0], seed=3) == bootstrap_mean_interval([1.0, 2.0], seed=3)


def test_align_clouds_recovers_scale_and_shift():
    import numpy as np

    rng = np.random.default_rng(0)
    src = rng.normal(size=(400, 3)) * [0.05, 0.03, 0.02]
    dst = src * [1.2, 1.0, 0.8] + [0.01, -0.02, 0.03]
    L, t = align_clouds(src, dst)
    assert np.abs(src @ L.T + t - dst).max() < 2e-3


def test_cli_help_has_an_example(capsys):
    from cmt_core.cli import main

    with pytest.raises(SystemExit):
        main(["bench", "--help"])
    text = capsys.readouterr().out
    assert "example:" in text and "--shard" in text and "--ablations" in text


def test_missing_real_objects_are_reported(micro_run, tmp_path, capsys):
    """A profile with real objects and no YCB folder says where it looked before running."""
    profile, opts, _ = micro_run
    missing = tmp_path / "no_ycb_here"
    run_bench(replace(profile, real_objects=1), replace(opts, out=tmp_path / "out", ycb=missing), limit=0)
    err = capsys.readouterr().err
    assert "no YCB scans" in err and str(missing) in err


def test_ycb_root_is_named_explicitly_never_guessed(tmp_path, monkeypatch):
    """--ycb, then --reference DIR/objects/ycb, then $CMT_YCB, then $CMT_REFERENCE_DIR; a
    reference folder beside the working directory is not picked up on its own."""
    from cmt_core.bench.runner import REFERENCE_ENV, YCB_ENV, ycb_root

    monkeypatch.delenv(YCB_ENV, raising=False)
    monkeypatch.delenv(REFERENCE_ENV, raising=False)
    (tmp_path / "shared" / "reference" / "objects" / "ycb").mkdir(parents=True)
    (tmp_path / "work").mkdir()
    monkeypatch.chdir(tmp_path / "work")
    assert ycb_root() is None
    monkeypatch.setenv(REFERENCE_ENV, str(tmp_path / "env_ref"))
    assert ycb_root() == tmp_path / "env_ref" / "objects" / "ycb"
    monkeypatch.setenv(YCB_ENV, str(tmp_path / "env_ycb"))
    assert ycb_root() == tmp_path / "env_ycb"
    assert ycb_root(reference=tmp_path / "ref") == tmp_path / "ref" / "objects" / "ycb"
    assert ycb_root(tmp_path / "mine", reference=tmp_path / "ref") == tmp_path / "mine"
