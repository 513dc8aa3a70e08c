"""``benchmarks/headline_rows.py``: the commands it runs and the table it pools, without running them."""

from __future__ import annotations

import json

import pytest
from repo_scripts import load_script


@pytest.fixture(scope="module")
def script():
    return load_script("benchmarks/headline_rows.py")


def test_rows_cover_demo_own_template_and_the_shadowhand_template(script):
    rows = script.rows_of(("shadowhand", "inspire", "mano"))
    assert rows[:3] == [("demo", h, h) for h in ("shadowhand", "inspire", "mano")]
    assert ("ycb", "shadowhand", "inspire") in rows and ("ycb", "shadowhand", "mano") in rows
    assert ("ycb", "shadowhand", "shadowhand") in rows and rows.count(("ycb", "shadowhand", "shadowhand")) == 1


def test_commands_are_the_users_commands(script, tmp_path):
    demo = script.command("demo", "mano", "mano", 2, 16, tmp_path, tmp_path)
    assert demo[2:5] == ["cmt_core.cli", "demo", "--hand"] and "--seed" in demo and demo[demo.index("--seed") + 1] == "2"
    assert "--pair-candidates" not in demo
    ycb = script.command("ycb", "shadowhand", "inspire", 0, 16, tmp_path, tmp_path, pair_candidates=2048)
    assert ycb[3] == "transfer" and ycb[ycb.index("--hand") + 1] == "inspire" and "--simulate" in ycb
    assert ycb[ycb.index("--template") + 1].endswith("mug_hold_handle_shadowhand.json")
    assert ycb[ycb.index("--object") + 1] == str(tmp_path / script.MUG)
    assert ycb[ycb.index("--pair-candidates") + 1] == "2048"


def test_table_pools_seeds_with_wilson_intervals(script, tmp_path):
    def summary(held, n=16, s=1.0):
        return {"simulation": {"grasps": n, "success": held / n}, "seconds_per_grasp": s}

    results = {("demo", "mano", "mano"): {0: summary(9), 1: summary(11, s=2.0)},
               ("ycb", "shadowhand", "mano"): {0: summary(16), 1: summary(0)}}
    text = script.table(results, [0, 1])
    lines = text.splitlines()
    assert lines[2].startswith("| `cmt demo` | MANO | 9/16 | 11/16 | 20/32 | 0.62 [")
    assert lines[2].endswith("| 1.50 |")
    assert "| YCB mug, ShadowHand template | MANO | 16/16 | 0/16 | 16/32 | 0.50 [0.34, 0.66] |" in lines[3]
    with pytest.raises(SystemExit, match="no simulation"):
        script.held_of({"hand": "mano", "simulation": {}})


def test_finished_runs_are_read_back_not_rerun(script, tmp_path, monkeypatch):
    kept = {"simulation": {"grasps": 16, "success": 0.5}, "seconds_per_grasp": 1.0}
    (tmp_path / "demo_mano_s3.json").write_text(json.dumps(kept))

    def no_run(*a, **k):
        raise AssertionError("a kept run was run again")

    monkeypatch.setattr(script.subprocess, "run", no_run)
    assert script.run_one("demo", "mano", "mano", 3, 16, tmp_path, tmp_path) == kept
