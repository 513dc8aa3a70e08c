"""``cmt eval-model``: the split, the scores, the baselines and the template sensitivity."""

from __future__ import annotations

import json
import zlib
from pathlib import Path

import pytest
import torch

from cmt_core.cli import main as cmt_main
from cmt_core.diffusion.config import ModelConfig
from cmt_core.diffusion.data import MapPairDataset, make_map_pair, write_map_pair
from cmt_core.diffusion.evaluation import nearest_copy, score_maps, select_pairs
from cmt_core.diffusion.synthetic import TASKS, synthetic_maps, synthetic_object
from cmt_core.diffusion.training import TrainConfig, train

TINY = ModelConfig.tiny()
pytestmark = pytest.mark.usefixtures("one_thread")


def _write(root: Path, category: str, template: int, target: int, task: str, grasp: int) -> None:
    """A pair whose target is the template stretched per axis (maps follow the shape)."""
    seed = zlib.crc32(f"{category}/{template}".encode())
    tp = synthetic_object(TINY.num_points, torch.Generator().manual_seed(seed))
    stretch = torch.tensor([1.0 + 0.05 * target, 1.0 - 0.03 * target, 1.0 + 0.02 * target])
    ap = synthetic_object(TINY.num_points, torch.Generator().manual_seed(seed)) * stretch
    tm, am = synthetic_maps(tp, task), synthetic_maps(ap, task)
    pair = make_map_pair(tp, tm["contact"], tm["part"], tm["direction"], ap, am["contact"], am["part"], am["direction"],
                         task_text="pick it up", target_object=f"{category}/{category}_{target:04d}")
    write_map_pair(root / category / f"{category}_{target:04d}_from_{category}_{template:04d}_g{grasp}.npz", pair,
                   template_object=f"{category}/{category}_{template:04d}")


@pytest.fixture(scope="module")
def pairs(tmp_path_factory):
    root = tmp_path_factory.mktemp("pairs")
    tasks = sorted(TASKS)
    for category in ("mug", "bowl"):  # seen, unseen
        for target in (1, 2, 7):
            for grasp, task in enumerate(tasks[:2]):
                _write(root, category, 0, target, task, grasp)
                if target != 1:
                    _write(root, category, 1, target, task, grasp)
        _write(root, category, 7, 1, tasks[0], 0)  # a held-out instance as template
    return root


def test_splits_hold_out_instances_and_unseen_categories(pairs):
    ds = MapPairDataset(pairs, train=False)
    seen = select_pairs(ds, "seen")
    assert seen and all(ds.object_id(i).startswith("mug/") and ds.object_id(i).endswith("_0007") for i in seen)
    assert all(not ds.template_id(i).endswith("_0007") for i in seen)
    unseen = select_pairs(ds, "unseen")
    assert unseen and all(ds.object_id(i).startswith("bowl/") and ds.template_id(i).endswith("_0000") for i in unseen)
    assert len(select_pairs(ds, "seen", max_pairs=2)) == 2


def test_normalised_copy_beats_the_metric_copy_on_stretched_targets(pairs):
    ds = MapPairDataset(pairs, train=False)
    from cmt_core.diffusion.data import collate_map_pairs

    batch = collate_map_pairs([ds[i] for i in select_pairs(ds, "seen")])
    norm = score_maps(*nearest_copy(batch, True), batch)
    metres = score_maps(*nearest_copy(batch, False), batch)
    assert norm["contact_iou"] > 0.7
    assert norm["contact_rms"] < metres["contact_rms"] and norm["contact_iou"] > metres["contact_iou"]
    perfect = score_maps(batch["target_contact"], batch["target_part"], batch["target_direction"], batch)
    assert perfect["contact_rms"] == 0 and perfect["contact_iou"] == 1 and abs(perfect["direction_cos"] - 1) < 1e-5


def test_cli_scores_a_checkpoint_beside_the_baselines(pairs, tmp_path, capsys):
    run = tmp_path / "run"
    train(pairs, run, model_config=TINY, progress=False,
          train_config=TrainConfig(batch_size=4, max_steps=3, val_at_start=False, val_every=100, checkpoint_every=100,
                                   val_objects="_0007$"))
    assert cmt_main(["eval-model", "--checkpoint", str(run), "--data", str(pairs), "--sampler-steps", "3", "--json",
                     "--no-progress"]) == 0
    captured = capsys.readouterr()
    out = json.loads(captured.out)
    assert out["split"] == "seen" and out["held_out"] == "_0007$" and out["pairs"] > 0 and out["sampler_steps"] == 3
    assert "older name" not in captured.err
    rows = out["rows"]
    assert set(rows) == {"model", "nearest copy (normalised)", "nearest copy (metres)", "all-zero contact"}
    for row in rows.values():
        assert 0 <= row["contact_iou"] <= 1 and 0 <= row["contact_rms"] <= 1 and -1 <= row["direction_cos"] <= 1
    assert rows["all-zero contact"]["contact_iou"] < 1 and rows["all-zero contact"]["part_acc"] >= 0
    sens = out["template_sensitivity"]
    assert sens["pairs"] > 0 and sens["model_change"] >= 0 and sens["copy_change"] > 0
    assert cmt_main(["eval-model", "--checkpoint", str(run), "--data", str(pairs), "--split", "unseen", "--steps", "2",
                     "--no-progress"]) == 0  # the older name of --sampler-steps still reads, with a note
    captured = capsys.readouterr()
    text = captured.out
    assert "unseen pairs" in text and "nearest copy (normalised)" in text and "template sensitivity" in text
    assert "DDIM-2" in text
    assert captured.err.strip().splitlines() == ["cmt eval-model: --steps is the older name of --sampler-steps"]


def test_sampler_steps_flag_and_its_older_name(capsys):
    """``cmt eval-model --sampler-steps`` is the sampler's steps, as on ``cmt transfer``;
    ``--steps`` sets the same, hidden from --help, with a note."""
    from cmt_core.cli import build_parser

    parser = build_parser()
    base = ["eval-model", "--data", "d"]
    assert parser.parse_args(base).sampler_steps == 50
    assert parser.parse_args([*base, "--sampler-steps", "7"]).sampler_steps == 7
    assert capsys.readouterr().err == ""
    old = parser.parse_args([*base, "--steps", "9"])
    assert old.sampler_steps == 9 and not hasattr(old, "steps")
    assert "--steps is the older name of --sampler-steps" in capsys.readouterr().err
    assert parser.parse_args(["transfer", "--template", "t.json", "--object", "o.ply", "--task", "x", "--out", "o.json",
                              "--sampler-steps", "7"]).sampler_steps == 7, "the same name as cmt transfer's"
    with pytest.raises(SystemExit):
        parser.parse_args([*base, "--steps", "0"])
    with pytest.raises(SystemExit):
        parser.parse_args(["eval-model", "--help"])
    shown = capsys.readouterr().out
    assert "--sampler-steps" in shown and "--steps " not in shown


def test_cli_without_pairs_of_the_split_says_what_to_build(tmp_path, capsys):
    root = tmp_path / "pairs"
    _write(root, "mug", 0, 1, sorted(TASKS)[0], 0)
    run = tmp_path / "run"
    train(root, run, model_config=TINY, progress=False,
          train_config=TrainConfig(batch_size=2, max_steps=1, val_at_start=False, val_every=100, checkpoint_every=100))
    assert cmt_main(["eval-model", "--checkpoint", str(run), "--data", str(root), "--no-progress"]) == 1
    assert "cmt data build" in capsys.readouterr().err
