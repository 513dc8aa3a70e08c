"""The shipped artefacts: the trained checkpoint loads offline, is small, and drives the demo
for every built-in hand (reduced settings: one grasp, a short recovery, no simulation)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from cmt_core.diffusion.checkpoint import load_checkpoint
from cmt_core.plugins import build_registry
from cmt_core.transfer import SHIPPED_CHECKPOINT, TransferConfig
from cmt_core.transfer.assets import DEMO_HANDS
from cmt_core.transfer.demo import run_demo

HANDS = [h for h in (*DEMO_HANDS, "gripper3") if h in build_registry().hand_names()]


def test_checkpoint_is_small_and_complete():
    files = {p.name: p.stat().st_size for p in SHIPPED_CHECKPOINT.iterdir()}
    assert {"model.safetensors", "config.json", "validation.json"} <= set(files)
    assert sum(files.values()) < 20e6, files
    ckpt = load_checkpoint(SHIPPED_CHECKPOINT)  # hash-checked weights
    assert ckpt.step > 0 and ckpt.model.config.text.kind != "hashing"
    history = json.loads((SHIPPED_CHECKPOINT / "validation.json").read_text())["validation"]
    errors = [e["val_contact_error"] for e in history if "val_contact_error" in e]
    assert len(errors) >= 2 and errors[-1] < errors[0], "training lowered the validation contact error"


@pytest.mark.parametrize("hand", HANDS)
def test_demo_with_the_shipped_model(hand, tmp_path):
    config = TransferConfig().with_recovery(steps=40, restarts=1)
    demo = run_demo(hand, tmp_path, num=1, simulate=False, pictures=False, config=config, progress=False)
    r = demo.result
    assert r.settings["checkpoint"] is not None and "assets" in r.settings["checkpoint"]
    assert r.task_match is not None and r.task_match.known
    c = r.maps["contact"]
    assert c.shape == (1, r.target.num_points) and 0 <= c.min() and c.max() <= 1
    assert np.isfinite(r.metrics[0]["contact_error"]) and np.isfinite(r.metrics[0]["penetration_mm"])
