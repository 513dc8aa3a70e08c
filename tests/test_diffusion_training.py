"""Training: over-fitting one pair, checkpoints and resume, interruption, CLI, torchrun."""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from cmt_core.cli import train as train_cli
from cmt_core.diffusion.checkpoint import load_checkpoint
from cmt_core.diffusion.config import ModelConfig
from cmt_core.diffusion.data import collate_map_pairs, write_map_pair
from cmt_core.diffusion.synthetic import synthetic_map_pair
from cmt_core.diffusion.text import HashingTextEncoder
from cmt_core.diffusion.training import TrainConfig, epoch_batches, DistInfo, train

REPO = Path(__file__).resolve().parents[1]
TINY = ModelConfig.tiny()


@pytest.fixture(autouse=True)
def _one_thread():
    """Tiny tensors: one intra-op thread avoids oversubscribing the 2 cores."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def write_pairs(root: Path, seeds, objects=None) -> Path:
    for i, seed in enumerate(seeds):
        pair = synthetic_map_pair(seed, TINY.num_points)
        if objects is not None:
            pair["target_object"] = objects[i]
        write_map_pair(root / f"pair{seed}.npz", pair)
    return root


def quiet(**kw) -> TrainConfig:
    base = dict(batch_size=4, val_at_start=False, val_every=10_000, checkpoint_every=10_000, log_every=1, seed=0)
    base.update(kw)
    return TrainConfig(**base)


def test_overfit_one_pair_reproduces_its_contact_map(tmp_path):
    """A tiny model trained on one (template, target, task) learns that target's contact map."""
    data = write_pairs(tmp_path / "one", [1])
    result = train(
        data, tmp_path / "run", model_config=TINY, val_data=data, progress=False,
        train_config=TrainConfig(
            lr=4e-3, batch_size=4, max_steps=200, val_every=200, val_at_start=True,
            val_sampler_steps=20, checkpoint_every=200, log_every=50,
        ),
    )
    (untrained, trained) = (v["val_contact_error"] for v in result.validation)
    truth = synthetic_map_pair(1, TINY.num_points)["target_contact"]
    all_zero = float(truth.square().mean().sqrt())  # error of predicting "no contact" everywhere
    assert trained < 0.35 * untrained, (untrained, trained)
    assert trained < 0.6 * all_zero, (trained, all_zero)
    lines = [json.loads(x) for x in (tmp_path / "run" / "metrics.jsonl").read_text().splitlines()]
    assert any("loss/contact_diff" in x for x in lines) and any("val_contact_error" in x for x in lines)


def test_resume_continues_exactly_where_training_stopped(tmp_path):
    data = write_pairs(tmp_path / "pairs", [0, 1, 2], ["a", "b", "b"])
    cfg = quiet(max_steps=4, checkpoint_every=2, val_every=2, val_max_pairs=1, val_sampler_steps=2)
    straight = train(data, tmp_path / "straight", model_config=TINY, train_config=cfg, progress=False)
    first = train(data, tmp_path / "resumed", model_config=TINY, train_config=quiet(**{**cfg.__dict__, "max_steps": 2}), progress=False)
    assert first.step == 2 and first.checkpoint.name == "step-00000002"
    second = train(data, tmp_path / "resumed", model_config=TINY, train_config=cfg, resume=True, progress=False)
    assert second.step == 4
    a = load_checkpoint(tmp_path / "straight").model.state_dict()
    b = load_checkpoint(tmp_path / "resumed").model.state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a), "a resumed run must match an uninterrupted one"
    assert [v["step"] for v in straight.validation] == [2, 4]


def test_resume_refuses_a_different_model_config(tmp_path):
    data = write_pairs(tmp_path / "pairs", [0])
    train(data, tmp_path / "run", model_config=TINY, train_config=quiet(max_steps=1, checkpoint_every=1), progress=False)
    other = ModelConfig.from_dict({"preset": "tiny", "cond_dim": 48})
    from cmt_core.errors import CheckpointError

    with pytest.raises(CheckpointError, match="different model config"):
        train(data, tmp_path / "run", model_config=other, train_config=quiet(max_steps=2), resume=True, progress=False)
    with pytest.raises(CheckpointError, match="--resume: no checkpoint"):
        train(data, tmp_path / "fresh", model_config=TINY, train_config=quiet(max_steps=2), resume=True, progress=False)


class InterruptingEncoder(HashingTextEncoder):
    """Raises KeyboardInterrupt (like Ctrl-C) when asked for the ``at``-th batch of texts."""

    def __init__(self, dim: int, at: int):
        super().__init__(dim)
        self.calls, self.at = 0, at

    def encode(self, texts):
        self.calls += 1
        if self.calls == self.at:
            raise KeyboardInterrupt
        return super().encode(texts)


def test_interruption_writes_a_checkpoint_to_resume_from(tmp_path):
    data = write_pairs(tmp_path / "pairs", [0, 1])
    cfg = quiet(max_steps=5, val_fraction=0.0)
    result = train(data, tmp_path / "run", model_config=TINY, train_config=cfg, progress=False,
                   text_encoder=InterruptingEncoder(TINY.text.dim, at=3))
    assert result.interrupted and result.step == 2
    assert load_checkpoint(tmp_path / "run").step == 2
    done = train(data, tmp_path / "run", model_config=TINY, train_config=cfg, resume=True, progress=False)
    assert done.step == 5 and not done.interrupted


def test_epoch_batches_shard_disjointly_across_ranks():
    per_rank = [epoch_batches(10, 2, epoch=3, seed=1, info=DistInfo(rank=r, world_size=2)) for r in range(2)]
    assert len(per_rank[0]) == len(per_rank[1]) == 2
    seen = [i for rank in per_rank for batch in rank for i in batch]
    assert len(seen) == len(set(seen)) == 8
    assert epoch_batches(1, 4, 0, 0, DistInfo()) == [[0, 0, 0, 0]]  # tiny sets fill a batch


def test_cli_registers_train_with_an_example(capsys):
    parser = argparse.ArgumentParser(prog="cmt")
    sub = parser.add_subparsers(dest="command")
    train_cli.register(sub)
    with pytest.raises(SystemExit):
        parser.parse_args(["train", "--help"])
    text = capsys.readouterr().out
    assert "example:" in text and "cmt train --data" in text and "--resume" in text and "torchrun" in text
    args = parser.parse_args(["train", "--data", "d", "--out", "o", "--max-steps", "3"])
    assert args.func is train_cli.run and args.max_steps == 3


def _config_file(tmp_path: Path, **train_kw) -> Path:
    cfg = {"model": {"preset": "tiny"}, "train": {"batch_size": 2, "val_at_start": False, "val_every": 1000, "checkpoint_every": 1, **train_kw}}
    path = tmp_path / "tiny.json"
    path.write_text(json.dumps(cfg))
    return path


def test_cli_handler_trains_and_resumes(tmp_path, capsys):
    data = write_pairs(tmp_path / "pairs", [0, 1])
    config = _config_file(tmp_path)
    base = ["--data", str(data), "--out", str(tmp_path / "run"), "--config", str(config), "--no-progress", "--json"]
    assert train_cli.main(base + ["--max-steps", "1"]) == 0
    assert json.loads(capsys.readouterr().out)["step"] == 1
    assert train_cli.main(["--data", str(data), "--out", str(tmp_path / "run"), "--resume", "--max-steps", "2", "--no-progress"]) == 0
    assert load_checkpoint(tmp_path / "run").step == 2
    assert train_cli.main(["--data", str(data), "--out", str(tmp_path / "none"), "--resume"]) == 1
    assert "cmt train --data DIR --out OUT" in capsys.readouterr().err


def test_torchrun_two_gloo_processes_complete_a_step(tmp_path):
    data = write_pairs(tmp_path / "pairs", [0, 1, 2, 3])
    config = _config_file(tmp_path)
    out = tmp_path / "ddp"
    env = dict(os.environ, OMP_NUM_THREADS="1", PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    cmd = [
        sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2",
        "-m", "cmt_core.cli.train", "--data", str(data), "--out", str(out), "--config", str(config),
        "--max-steps", "1", "--no-progress",
    ]
    proc = subprocess.run(cmd, env=env, cwd=REPO, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    ck = load_checkpoint(out)
    assert ck.step == 1
    assert ck.training_state()["world_size"] == 2


def test_run_config_reads_toml(tmp_path):
    from cmt_core.diffusion.training import load_run_config

    path = tmp_path / "run.toml"
    path.write_text('[model]\npreset = "paper"\nnum_points = 4096\n[model.ablation]\nuse_text = false\n[train]\nbatch_size = 56\n')
    model, tcfg = load_run_config(path)
    assert model.num_points == 4096 and model.backbone == ModelConfig.paper().backbone
    assert not model.ablation.use_text and tcfg.batch_size == 56 and tcfg.lr == 2e-4
    path.write_text("[modle]\n")
    with pytest.raises(ValueError, match="unknown tables"):
        load_run_config(path)


def _copy_pairs(num_points: int) -> tuple[list[dict], torch.Tensor]:
    """Two templates on one object that differ only in where the contact is (two task axes),
    each carried to a stretched copy of the object, both with the same neutral text."""
    from cmt_core.diffusion.data import make_map_pair
    from cmt_core.diffusion.synthetic import TASKS, synthetic_maps, synthetic_object

    g = torch.Generator().manual_seed(3)
    template = synthetic_object(num_points, g)
    target = template[torch.randperm(num_points, generator=g)] * torch.tensor([1.3, 0.8, 1.1])
    pairs = []
    for task in sorted(TASKS)[:2]:
        tm, am = synthetic_maps(template, task), synthetic_maps(target, task)
        pairs.append(make_map_pair(template, tm["contact"], tm["part"], tm["direction"], target, am["contact"], am["part"],
                                   am["direction"], task_text="pick it up", target_object=f"copy-{task}"))
    return pairs, target


def test_tiny_model_copies_the_template_it_is_given(tmp_path):
    """Trained on two templates of one object with the same text, the model's sampled
    target contact follows whichever template it is given (the maps come from the template,
    not from the text or the target's shape)."""
    pairs, _ = _copy_pairs(TINY.num_points)
    for i, pair in enumerate(pairs):
        write_map_pair(tmp_path / "pairs" / f"p{i}.npz", pair)
    result = train(tmp_path / "pairs", tmp_path / "run", model_config=TINY, val_data=tmp_path / "pairs", progress=False,
                   train_config=quiet(lr=4e-3, max_steps=150, batch_size=4))
    model = load_checkpoint(result.checkpoint).model
    batch = collate_map_pairs([{**p, "task_text": "pick it up"} for p in pairs])
    out = model.sample(batch["template_points"], batch["template_contact"], batch["template_part"],
                       batch["template_direction"], batch["target_points"], texts=batch["task_text"], steps=20,
                       generator=torch.Generator().manual_seed(0))["contact"]
    truth = batch["target_contact"]
    err = (out[:, None] - truth[None]).square().mean(-1).sqrt()  # (sampled with template i, truth j)
    assert err[0, 0] < 0.5 * err[0, 1] and err[1, 1] < 0.5 * err[1, 0], err
