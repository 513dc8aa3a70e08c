"""Bad arguments end before any work: one line, exit 1 (2 from argparse), nothing written.

Every case runs in-process with the hand and model loaders replaced by ones that fail the
test, so a case passes only when its argument is refused before a hand or the model loads.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from cmt_core.cli import main

ROOT = Path(__file__).resolve().parents[1]
TEMPLATES = ROOT / "cmt_core" / "assets" / "templates"
GRASPS = str(TEMPLATES / "mug_hold_handle_shadowhand.json")
MUG = str(TEMPLATES / "template_mug.ply")


@pytest.fixture
def inputs(tmp_path):
    """A maps file, a point cloud and an output folder name under tmp_path."""
    rng = np.random.default_rng(0)
    np.savez(tmp_path / "maps.npz", points=rng.random((300, 3)), normals=rng.random((300, 3)),
             contact=rng.random((2, 300)))
    np.save(tmp_path / "cloud.npy", rng.random((400, 3)) * 0.1)
    return tmp_path


@pytest.fixture
def nothing_loads(monkeypatch):
    """Loading a hand or the transfer model fails the test."""
    from cmt_core import specs
    from cmt_core.transfer import model_store

    def no(*a, **k):
        raise AssertionError("a hand or the model was loaded before the arguments were checked")

    monkeypatch.setattr(specs.HandSpec, "load", no)
    monkeypatch.setattr(model_store, "load_transfer_model", no)


T = ["transfer", "--template", GRASPS, "--object", MUG, "--task", "hold the mug by its handle"]
# (argv with {d} for the input folder, exit code, words the last line must hold)
CASES = {
    "demo --num 0": (["demo", "--num", "0"], 2, "at least 1"),
    "demo --num -3": (["demo", "--num", "-3"], 2, "at least 1"),
    "demo --num huge": (["demo", "--num", "100000"], 2, "at most"),
    "demo --simulator mujoco": (["demo", "--simulator", "mujoco"], 1, "unknown simulator 'mujoco'"),
    "demo --hand": (["demo", "--hand", "robotiq"], 1, "registered hands"),
    "demo --checkpoint": (["demo", "--checkpoint", "{d}/no_model"], 1, "no_model"),
    "demo --pair-candidates -1": (["demo", "--pair-candidates", "-1"], 2, "--pair-candidates"),
    "demo --selection sim --simulator": (["demo", "--no-simulate", "--selection", "sim", "--simulator", "mujoco"], 1,
                                         "unknown simulator 'mujoco'"),
    "transfer --steps -1": (T + ["--steps", "-1"], 2, "--steps"),
    "transfer --restarts 0": (T + ["--restarts", "0"], 2, "--restarts"),
    "transfer --pair-candidates -1": (T + ["--pair-candidates", "-1"], 2, "--pair-candidates"),
    "transfer --trials 0": (T + ["--simulate", "--trials", "0"], 2, "--trials"),
    "transfer --scale 0": (T + ["--scale", "0"], 2, "above 0"),
    "transfer --points": (T + ["--points", "10"], 2, "at least 256"),
    "transfer --simulator": (T + ["--simulator", "mujoco"], 1, "unknown simulator 'mujoco'"),
    "transfer --simulate cloud": (["transfer", "--template", GRASPS, "--object", "{d}/cloud.npy", "--task", "t",
                                   "--simulate"], 1, "point cloud"),
    "transfer maps as template": (["transfer", "--template", "{d}/maps.npz", "--object", MUG, "--task", "t"], 1,
                                  "is a maps file, not a grasp file; pass it to `cmt recover --maps`"),
    "transfer missing template": (["transfer", "--template", "{d}/mug_shadowhand.json", "--object", MUG, "--task",
                                   "t"], 1, "mug_hold_handle_shadowhand.json"),
    "transfer missing object": (["transfer", "--template", GRASPS, "--object", "{d}/new_mug.obj", "--task", "t"], 1,
                                "no such file"),
    "transfer empty task": (["transfer", "--template", GRASPS, "--object", MUG, "--task", " "], 1, "--task is empty"),
    "transfer --hand": (T + ["--hand", "robotiq"], 1, "registered hands"),
    "transfer --check-trials alone": (T + ["--check-trials", "2"], 1, "add --selection sim"),
    "transfer --check-candidates 0": (T + ["--selection", "sim", "--check-candidates", "0"], 2, "at least 1"),
    "transfer --check-simulator": (T + ["--selection", "sim", "--check-simulator", "mujoco"], 1,
                                   "unknown simulator 'mujoco'"),
    "transfer --selection sim cloud": (["transfer", "--template", GRASPS, "--object", "{d}/cloud.npy", "--task", "t",
                                        "--selection", "sim"], 1, "point cloud"),
    "recover --num -3": (["recover", "--maps", "{d}/maps.npz", "--object", MUG, "--hand", "mano", "--num", "-3"], 2,
                         "at least 1"),
    "recover --num 0": (["recover", "--maps", "{d}/maps.npz", "--object", MUG, "--hand", "mano", "--num", "0"], 2,
                        "at least 1"),
    "recover --restarts 0": (["recover", "--maps", "{d}/maps.npz", "--object", MUG, "--hand", "mano", "--restarts",
                              "0"], 2, "--restarts"),
    "recover --pair-candidates x": (["recover", "--maps", "{d}/maps.npz", "--object", MUG, "--hand", "mano",
                                     "--pair-candidates", "x"], 2, "--pair-candidates"),
    "recover --check-trials without sim": (["recover", "--maps", "{d}/maps.npz", "--object", MUG, "--hand", "mano",
                                            "--check-trials", "2"], 1, "add --selection sim"),
    "recover --selection sim cloud": (["recover", "--maps", "{d}/maps.npz", "--object", "{d}/cloud.npy", "--hand",
                                       "mano", "--selection", "sim"], 1, "point cloud"),
    "recover --selection sim --check-simulator": (["recover", "--maps", "{d}/maps.npz", "--object", MUG, "--hand",
                                                   "mano", "--selection", "sim", "--check-simulator", "mujoco"], 1,
                                                  "unknown simulator 'mujoco'"),
    "recover grasps as maps": (["recover", "--maps", GRASPS, "--object", MUG, "--hand", "mano"], 1,
                               "is a grasp file, not a maps file"),
    "recover --hand": (["recover", "--maps", "{d}/maps.npz", "--object", MUG, "--hand", "robotiq"], 1,
                       "registered hands"),
    "maps maps as grasps": (["maps", "--grasps", "{d}/maps.npz"], 1, "is a maps file, not a grasp file"),
    "maps mesh as grasps": (["maps", "--grasps", MUG], 1, "is a mesh, not a grasp file"),
    "evaluate --simulator": (["evaluate", "--grasps", GRASPS, "--simulator", "mujoco"], 1, "unknown simulator"),
    "evaluate --friction": (["evaluate", "--grasps", GRASPS, "--friction", "-1"], 2, "at least 0"),
    "evaluate --mass and --density": (["evaluate", "--grasps", GRASPS, "--mass", "0.1", "--density", "500"], 1,
                                      "not both"),
    "synthesize cloud": (["synthesize", "--hand", "mano", "--object", "{d}/cloud.npy"], 1, "point cloud"),
    "synthesize --num 0": (["synthesize", "--hand", "mano", "--object", MUG, "--num", "0"], 2, "at least 1"),
    "synthesize --approach": (["synthesize", "--hand", "mano", "--object", MUG, "--approach", "up"], 1, "--approach"),
    "show mesh": (["show", MUG], 1, "is a mesh"),
    "data --profile": (["data", "build", "--out", "{d}/out/data", "--profile", "huge"], 1, "unknown --profile"),
    "data --shard": (["data", "build", "--out", "{d}/out/data", "--shard", "3/2"], 2, "K/N"),
    "bench --hands": (["bench", "--out", "{d}/out/bench", "--hands", "robotiq"], 1, "registered hands"),
    "train --lr": (["train", "--data", "{d}", "--out", "{d}/out/run", "--lr", "0"], 2, "above 0"),
}
WRITES = {"demo", "transfer", "recover", "maps", "synthesize", "evaluate", "show"}


@pytest.mark.parametrize("case", list(CASES))
def test_bad_argument_fails_first_in_one_line(case, inputs, nothing_loads, capsys, monkeypatch):
    argv, code, words = CASES[case]
    monkeypatch.chdir(inputs)  # default output folders (cmt_demo/, pictures/) land here
    argv = [a.replace("{d}", str(inputs)) for a in argv]
    if argv[0] in WRITES and "--out" not in argv and argv[0] not in ("demo", "show", "evaluate"):
        argv += ["--out", str(inputs / "out" / "result.json")]
    before = sorted(p.name for p in inputs.iterdir())
    t0 = time.perf_counter()
    try:
        got = main(argv)
    except SystemExit as exc:  # argparse
        got = exc.code
    seconds = time.perf_counter() - t0
    err = capsys.readouterr().err.strip().splitlines()
    assert got == code, err
    assert err and words in err[-1], err
    assert "Traceback" not in "\n".join(err)
    if code == 1:
        assert len(err) == 1, err
    assert sorted(p.name for p in inputs.iterdir()) == before, "a refused command wrote something"
    assert seconds < 5.0


def test_large_num_warns_with_the_expected_time(capsys):
    from cmt_core.cli.checks import LARGE_NUM, Checker

    import argparse
    import warnings

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        Checker(argparse.Namespace(command="transfer")).num(LARGE_NUM)
        Checker(argparse.Namespace(command="transfer")).num(1000)
    assert len(caught) == 1
    assert "--num 1000" in str(caught[0].message) and "min" in str(caught[0].message)


def test_a_refused_console_command_prints_one_line(tmp_path):
    """As the console command (a fresh interpreter, the registry built from the entry points)."""
    out = tmp_path / "demo"
    proc = subprocess.run([sys.executable, "-m", "cmt_core.cli", "demo", "--simulator", "mujoco", "--out", str(out)],
                          capture_output=True, text=True, timeout=120)
    lines = [ln for ln in proc.stderr.splitlines() if not ln.startswith("cmt: warning:")]
    assert proc.returncode == 1 and len(lines) == 1 and "unknown simulator 'mujoco'" in lines[0], proc.stderr
    assert not out.exists()


def test_points_floor_matches_the_pipeline():
    from cmt_core.cli.checks import MIN_POINTS
    from cmt_core.transfer.config import MIN_TARGET_POINTS

    assert MIN_POINTS == MIN_TARGET_POINTS


def test_demo_removes_its_inputs_when_the_run_fails(tmp_path, monkeypatch):
    """The demo's generated mugs exist only while the run goes on; a failure takes them away."""
    from cmt_core.transfer import demo, pipeline

    seen = {}

    def failing_run(self, *a, **k):
        seen["files"] = sorted(p.name for p in (tmp_path / "demo").iterdir())
        raise KeyboardInterrupt

    monkeypatch.setattr(pipeline.TransferPipeline, "run", failing_run)
    with pytest.raises(KeyboardInterrupt):
        demo.run_demo("shadowhand", tmp_path / "demo", num=1, simulate=False, pictures=False)
    assert "novel_mug.ply" in seen["files"] and "template_mug.ply" in seen["files"]
    assert not (tmp_path / "demo").exists()
