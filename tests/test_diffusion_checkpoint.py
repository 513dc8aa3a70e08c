"""Checkpoints: round trip, atomic replacement, and clear refusals of bad files."""

from __future__ import annotations

import dataclasses
import json

import pytest
import torch

from cmt_core.diffusion.checkpoint import load_checkpoint, resolve_checkpoint, save_checkpoint, write_latest
from cmt_core.diffusion.config import AblationConfig, ModelConfig
from cmt_core.diffusion.data import collate_map_pairs
from cmt_core.diffusion.model import CascadedTransferModel
from cmt_core.diffusion.synthetic import synthetic_map_pair
from cmt_core.diffusion.text import HashingTextEncoder
from cmt_core.errors import CheckpointError

TINY = ModelConfig.tiny()


@pytest.fixture(autouse=True)
def _one_thread():
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture
def saved(tmp_path):
    torch.manual_seed(0)
    model = CascadedTransferModel(TINY, text_encoder=HashingTextEncoder(TINY.text.dim))
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)
    batch = collate_map_pairs([synthetic_map_pair(0, TINY.num_points)])
    model.loss(batch)["total"].backward()
    opt.step()
    path = save_checkpoint(tmp_path / "ck", model, step=7, optimizer=opt, train_config={"lr": 1e-3})
    return model, opt, path, batch


def test_round_trip_gives_the_same_model(saved):
    model, opt, path, batch = saved
    ck = load_checkpoint(path, text_encoder=HashingTextEncoder(TINY.text.dim))
    assert ck.step == 7 and ck.train_config == {"lr": 1e-3} and ck.model.config == TINY
    for k, v in model.state_dict().items():
        assert torch.equal(v, ck.model.state_dict()[k])
    args = [batch[k] for k in ("template_points", "template_contact", "template_part", "template_direction", "target_points")]
    a = model.sample(*args, texts=batch["task_text"], steps=2, generator=torch.Generator().manual_seed(0))
    b = ck.model.sample(*args, texts=batch["task_text"], steps=2, generator=torch.Generator().manual_seed(0))
    assert torch.equal(a["contact"], b["contact"])
    state = ck.training_state()
    fresh = torch.optim.Adam(ck.model.parameters(), lr=1e-3)
    fresh.load_state_dict(state["optimizer"])
    assert state["step"] == 7


def test_files_are_written_atomically(saved, tmp_path):
    model, opt, path, _ = saved
    assert sorted(p.name for p in path.iterdir()) == ["config.json", "model.safetensors", "training_state.pt"]
    save_checkpoint(path, model, step=8)  # replace in place
    assert load_checkpoint(path).step == 8
    leftovers = [p.name for p in tmp_path.rglob("*") if ".tmp" in p.name or ".old" in p.name or p.suffix == ".part"]
    assert leftovers == []


def test_training_output_directory_resolves_to_latest(saved, tmp_path):
    model, _, _, _ = saved
    run = tmp_path / "run"
    save_checkpoint(run / "checkpoints" / "step-00000002", model, step=2)
    save_checkpoint(run / "checkpoints" / "step-00000005", model, step=5)
    assert resolve_checkpoint(run).name == "step-00000005"
    write_latest(run / "checkpoints", "step-00000002")
    assert load_checkpoint(run).step == 2


def test_corrupt_weights_are_refused(saved):
    _, _, path, _ = saved
    weights = path / "model.safetensors"
    data = bytearray(weights.read_bytes())
    data[len(data) // 2] ^= 0xFF
    weights.write_bytes(bytes(data))
    with pytest.raises(CheckpointError, match="corrupt.*cmt train --data"):
        load_checkpoint(path)


def test_truncated_weights_are_refused(saved):
    _, _, path, _ = saved
    weights = path / "model.safetensors"
    weights.write_bytes(weights.read_bytes()[:100])
    with pytest.raises(CheckpointError, match="corrupt"):
        load_checkpoint(path)


def test_mismatched_weights_are_refused(saved):
    _, _, path, _ = saved
    meta = json.loads((path / "config.json").read_text())
    meta["model"]["cond_dim"] = 48  # weights were made with 32
    (path / "config.json").write_text(json.dumps(meta))
    with pytest.raises(CheckpointError, match="do not match its model config.*cmt train"):
        load_checkpoint(path)


def test_a_different_expected_config_is_refused(saved):
    _, _, path, _ = saved
    other = dataclasses.replace(TINY, ablation=AblationConfig(use_text=False))
    with pytest.raises(CheckpointError, match="different model config.*use_text"):
        load_checkpoint(path, expected_config=other)


def test_missing_and_foreign_checkpoints_are_refused(tmp_path):
    with pytest.raises(CheckpointError, match="no checkpoint at .*cmt train --data DIR --out"):
        load_checkpoint(tmp_path / "nowhere")
    (tmp_path / "empty").mkdir()
    with pytest.raises(CheckpointError, match="holds no cmt diffusion checkpoint"):
        load_checkpoint(tmp_path / "empty")
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "model.safetensors").write_bytes(b"weights of something else")
    (foreign / "config.json").write_text(json.dumps({"format": "something-else"}))
    with pytest.raises(CheckpointError, match="not a cmt diffusion checkpoint"):
        load_checkpoint(foreign)
    (foreign / "config.json").write_text("{ not json")
    with pytest.raises(CheckpointError, match="corrupt"):
        load_checkpoint(foreign)


def test_inconsistent_training_state_is_refused(saved):
    model, opt, path, _ = saved
    torch.save({"step": 3, "optimizer": opt.state_dict()}, path / "training_state.pt")
    with pytest.raises(CheckpointError, match="inconsistent"):
        load_checkpoint(path).training_state()


def test_configs_saved_before_the_design_switches_load_as_the_paper_design():
    from cmt_core.diffusion.checkpoint import upgrade_model_dict
    from cmt_core.diffusion.config import ModelConfig

    old = ModelConfig.paper_design().to_dict()
    for key in ("prior", "prediction", "contact_weight"):
        old.pop(key)
    assert ModelConfig.from_dict(upgrade_model_dict(old)) == ModelConfig.paper_design()
    new = ModelConfig().to_dict()
    assert upgrade_model_dict(new) == new and ModelConfig.from_dict(upgrade_model_dict(new)) == ModelConfig()
