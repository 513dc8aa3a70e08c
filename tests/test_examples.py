"""The example scripts (examples/*.py) run end to end, in reduced form.

Each test calls a script's ``main([...])`` with a tiny untrained checkpoint, 256 object
points and a few recovery steps, then checks what it wrote: the grasp file (hand, pose
count, joints within limits, finite metrics) and its maps (contact (B, N) in [0, 1], part
labels, unit directions).
"""

from __future__ import annotations

import importlib
import math
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from cmt_core.grasp_file import GraspSet, load_grasp_file, save_grasp_file
from cmt_core.parts import NUM_PARTS
from cmt_core.plugins import build_registry
from cmt_core.testing import load_registered_hand
from cmt_core.transfer.assets import template_grasp_file

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
SCRIPTS = ("transfer_shadowhand", "transfer_inspire", "transfer_mano", "cross_embodiment", "ycb_transfer",
           "third_party_hand")
N = 256  #: object points in every reduced run
METRICS = ("contact_error", "penetration_mm", "coverage", "energy")


def example(name: str):
    """The example script ``examples/<name>.py`` as a module (it imports its sibling ``_common``)."""
    if str(EXAMPLES) not in sys.path:
        sys.path.insert(0, str(EXAMPLES))
    return importlib.import_module(name)


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory) -> Path:
    from cmt_core.diffusion import CascadedTransferModel, ModelConfig
    from cmt_core.diffusion.checkpoint import save_checkpoint

    torch.manual_seed(0)
    path = tmp_path_factory.mktemp("model") / "ckpt"
    save_checkpoint(path, CascadedTransferModel(ModelConfig.tiny()), step=0)
    return path


@pytest.fixture(scope="module")
def template_args(tmp_path_factory) -> list[str]:
    """No options when the shipped ShadowHand template exists (the documented path); else
    ``--template`` of a constructive ShadowHand grasp on the same template mug."""
    if template_grasp_file("shadowhand") is not None:
        return []
    from cmt_core.objects.cloud import ObjectCloud
    from cmt_core.recovery import constructive_grasp
    from cmt_core.transfer.demo import demo_objects

    folder = tmp_path_factory.mktemp("template")
    mug, _ = demo_objects(folder)
    hand = load_registered_hand("shadowhand")
    cloud = ObjectCloud.from_file(mug, 1024)
    # from +x: the generated mug's handle side
    pose = constructive_grasp(hand, cloud.sdf("grid", resolution=48), cloud.points, torch.tensor([[1.0, 0, 0]]),
                              steps=40, shifts=(0.0,))
    path = folder / "template_shadowhand.json"
    save_grasp_file(GraspSet.from_poses(hand, pose, object_mesh=mug.name, task="hold the mug by its handle"), path)
    return ["--template", str(path)]


@pytest.fixture
def reduced(checkpoint, template_args, tmp_path) -> list[str]:
    return ["--out", str(tmp_path), "--checkpoint", str(checkpoint), "--points", str(N), "--recovery-steps", "20",
            "--restarts", "1", *template_args]


def template_hand(hand: str, template_args: list[str]) -> str:
    """The hand whose template a single-hand example uses (its own when one ships)."""
    if not template_args and template_grasp_file(hand) is not None:
        return hand
    return "shadowhand"


def check_outputs(path: Path, hand: str, from_hand: str, num: int, *, simulated: bool = False) -> None:
    assert path.is_file(), f"{path} was not written"
    gs = load_grasp_file(path)
    assert gs.hand == hand
    assert gs.extra["transfer"]["template_hand"] == from_hand
    assert len(gs.grasps) == num
    assert gs.object_path().is_file()
    model = load_registered_hand(hand)
    poses = gs.poses(model)  # joints by name, within the limits
    assert poses.shape == (num, 9 + model.num_joints) and torch.isfinite(poses).all()
    for g in gs.grasps:
        for key in METRICS:
            assert key in g.metrics and math.isfinite(g.metrics[key]), (key, g.metrics.get(key))
        assert 0.0 <= g.metrics["coverage"] <= 1.0 and g.metrics["penetration_mm"] >= 0.0
        assert 0.0 <= g.metrics["contact_error"] <= 1.0
        if simulated:
            assert isinstance(g.metrics["sim_success"], bool)
        else:
            assert "sim_success" not in g.metrics
    with np.load(path.with_name(gs.extra["transfer"]["maps"])) as maps:
        assert maps["points"].shape == (N, 3)
        contact, part, direction = maps["contact"], maps["part"], maps["direction"]
        assert contact.shape == (num, N) and ((contact >= 0) & (contact <= 1)).all()
        assert part.shape == (num, N) and ((part >= 0) & (part < NUM_PARTS)).all()
        assert direction.shape == (num, N, 3)
        np.testing.assert_allclose(np.linalg.norm(direction, axis=-1), 1.0, atol=1e-4)


def table_column(printed: str) -> list[str]:
    """The object (or, without one, the hand) column of each row of the table an example printed, cut at the
    spans of the dashed rule under the header (cells may hold spaces); a simulated run's
    table leads with SR and the simulator, so the column is found by its header."""
    import re

    lines = printed.splitlines()
    header = next(i for i, line in enumerate(lines) if {"hand", "object"} & set(line.split()))
    spans = [m.span() for m in re.finditer(r"-+", lines[header + 1])]
    names = [lines[header][a:b].strip() for a, b in spans]
    a, b = spans[names.index("object") if "object" in names else names.index("hand")]
    return [line[a:b].strip() for line in lines[header + 2 :] if line.strip() and not line.startswith("wrote ")]


@pytest.mark.parametrize("name", SCRIPTS)
def test_help_shows_the_documented_command(name, capsys):
    module = example(name)
    assert f"python examples/{name}.py" in module.__doc__
    with pytest.raises(SystemExit) as exc:
        module.main(["--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert f"python examples/{name}.py" in out and "--no-simulate" in out and "--checkpoint" in out


SINGLE_HAND_RUNS = [  # inspire also runs the simulator (1 grasp); mano takes another category and task
    pytest.param("shadowhand", [], "mug", "hold the mug by its handle", False, id="shadowhand"),
    pytest.param("inspire", [], "mug", "hold the mug by its handle", True, id="inspire-simulated"),
    pytest.param("mano", ["--category", "bowl"], "bowl", "hold the bowl from the side", False, id="mano-bowl"),
]


@pytest.mark.parametrize("hand, flags, category, task, simulate", SINGLE_HAND_RUNS)
def test_single_hand_example(hand, flags, category, task, simulate, reduced, template_args, tmp_path, capsys):
    num = 1 if simulate else 2
    sim = ["--simulator", "geometry"] if simulate else ["--no-simulate"]
    assert example(f"transfer_{hand}").main([*reduced, "--num", str(num), *sim, *flags]) == 0
    path = tmp_path / f"{category}_0007_{hand}.json"
    check_outputs(path, hand, template_hand(hand, template_args), num, simulated=simulate)
    assert load_grasp_file(path).task == task
    printed = capsys.readouterr().out
    assert table_column(printed) == [hand]
    assert ("(geometry)" in printed) == simulate


def test_cross_embodiment(reduced, tmp_path, capsys):
    argv = [*reduced, "--num", "1", "--no-simulate", "--hands", "inspire", "mano"]
    assert example("cross_embodiment").main(argv) == 0
    for hand in ("inspire", "mano"):
        check_outputs(tmp_path / f"mug_0007_{hand}.json", hand, "shadowhand", 1)
    assert table_column(capsys.readouterr().out) == ["inspire", "mano"]


def test_ycb_mug(reference_dir, reduced, tmp_path, capsys):
    argv = [*reduced, "--num", "1", "--no-simulate", "--reference", str(reference_dir), "--objects", "025_mug"]
    assert example("ycb_transfer").main(argv) == 0
    path = tmp_path / "025_mug_shadowhand.json"
    check_outputs(path, "shadowhand", "shadowhand", 1)
    gs = load_grasp_file(path)
    assert gs.object_path().resolve() == (reference_dir / "objects" / "ycb" / "025_mug" / "nontextured.stl").resolve()
    assert gs.task == "hold the mug by its handle"
    assert table_column(capsys.readouterr().out) == ["025_mug"]


def test_ycb_skips_without_reference(tmp_path, capsys):
    out = tmp_path / "out"
    assert example("ycb_transfer").main(["--reference", str(tmp_path / "missing"), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "skipping" in printed and "--reference" in printed
    assert not out.exists()


def test_third_party_hand(reduced, tmp_path):
    if "gripper3" not in build_registry().hand_names():
        pytest.skip("the example plugin gripper3 is not installed (pip install -e examples/hand_plugin)")
    assert example("third_party_hand").main([*reduced, "--num", "1", "--no-simulate"]) == 0
    check_outputs(tmp_path / "mug_0007_gripper3.json", "gripper3", "shadowhand", 1)


def test_missing_template_says_how_to_make_one(tmp_path, monkeypatch):
    common = example("_common")
    monkeypatch.setattr(common, "template_grasp_file", lambda hand: None)
    with pytest.raises(SystemExit) as exc:
        example("transfer_inspire").main(["--out", str(tmp_path), "--no-simulate"])
    assert "--template" in str(exc.value) and "cmt_core.transfer.assets" in str(exc.value)


def test_older_steps_flag_still_reads(capsys):
    """``--steps``, the examples' older name of ``--recovery-steps``, sets the same value and
    says so in one line."""
    p = example("_common").parser("doc")
    assert p.parse_args(["--steps", "30"]).recovery_steps == 30
    assert "--steps is the older name of --recovery-steps" in capsys.readouterr().err
    assert p.parse_args([]).recovery_steps == 200 and "--steps" not in p.format_help()
