"""The ``sim`` selection: a short simulation among each grasp's best-scoring candidates."""

from __future__ import annotations

import pytest
import torch

from cmt_core import build_registry
from cmt_core.recovery.score import CandidateFeatures
from cmt_core.testing.pinch import box_mesh, pinch_grasp
from cmt_core.transfer.config import SimCheck
from cmt_core.transfer.selection import Ranking, choose
from cmt_core.transfer.sim_check import check_by_simulation

HALF = 0.0175  #: m, half edge of the test box


@pytest.fixture(scope="module")
def setup():
    registry = build_registry()
    hand = registry.load_hand("shadowhand", surface_points=512)
    held = pinch_grasp(hand, HALF).pose[0]
    away = held.clone()
    away[:3] += torch.tensor([0.0, 0.0, 0.06], dtype=away.dtype)  # slid 6 cm along the box: no pinch
    return registry, hand, held, away


def _ranking(candidates: torch.Tensor, scores: torch.Tensor) -> Ranking:
    g, k, _ = candidates.shape
    zeros = torch.zeros(g * k)
    feats = CandidateFeatures(zeros, zeros, zeros, zeros)
    return Ranking(candidates, scores, scores.clone(), feats, restarts=k, rule="physics")


@pytest.mark.parametrize("checked, expect_held", [(1, False), (2, True)])
def test_check_keeps_the_candidate_that_holds(setup, checked, expect_held):
    """Grasp 0 ranks a hand beside the box above a pinch that holds: checking two candidates
    picks the pinch, checking one keeps the score's choice. Grasp 1 ranks the pinch first
    and keeps it either way (the better score wins ties of held share)."""
    registry, hand, held, away = setup
    candidates = torch.stack([torch.stack([away, held]), torch.stack([held, held])])
    ranking = _ranking(candidates, torch.tensor([[0.0, 1.0], [0.0, 1.0]]))
    by_score = choose(ranking, ranking.scores.argmin(-1))
    out = check_by_simulation(registry, hand, by_score, box_mesh(HALF),
                              SimCheck(candidates=checked, trials=2, simulator="geometry"))
    assert out.chosen.tolist() == ([1, 0] if expect_held else [0, 0])
    assert torch.equal(out.poses[0], held if expect_held else away)
    info = out.info[0]["sim_check"]
    assert info["simulator"] == "geometry" and info["checked"] == checked and info["trials"] == 2
    assert len(info["rates"]) == checked and info["rates"][0] == 0.0
    if expect_held:
        assert info["rate"] > 0.5 and info["score_rank"] == 1
    assert out.info[1]["sim_check"]["score_rank"] == 0
    assert out.info[1]["sim_check"]["rate"] > 0.5
    # the re-chosen grasp's bookkeeping follows the candidate actually returned
    assert out.info[0]["selection_score"] == float(ranking.scores[0, out.chosen[0]])


def test_check_needs_the_ranking(setup):
    registry, hand, held, _ = setup
    from cmt_core.transfer.selection import Selection

    bare = Selection(held[None], torch.zeros(1, dtype=torch.long), torch.zeros(1, 1), [{}])
    with pytest.raises(ValueError, match="ranked candidates"):
        check_by_simulation(registry, hand, bare, box_mesh(HALF), SimCheck(simulator="geometry"))


@pytest.mark.parametrize("field, value", [("candidates", 0), ("trials", 0)])
def test_check_settings_are_checked(field, value):
    with pytest.raises(ValueError, match="at least 1"):
        SimCheck(**{field: value})


@pytest.mark.filterwarnings("ignore:the target fits the template")
def test_pipeline_sim_selection_records_its_check(tmp_path):
    """``selection="sim"`` through the pipeline: each returned grasp is one of its K
    candidates, records the check, and the settings name it; a point-cloud target is
    refused before any sampling."""
    import numpy as np

    from cmt_core.diffusion import CascadedTransferModel, ModelConfig
    from cmt_core.diffusion.checkpoint import save_checkpoint
    from cmt_core.transfer import TransferConfig, TransferError, TransferPipeline
    from cmt_core.transfer.assets import template_grasp_file
    from cmt_core.transfer.demo import DEMO_TASK, demo_objects

    torch.manual_seed(0)
    ckpt = save_checkpoint(tmp_path / "tiny", CascadedTransferModel(ModelConfig.tiny()), step=0)
    template_mesh, target_mesh = demo_objects(tmp_path / "mugs")
    config = TransferConfig(num_points=256, selection="sim", samples_per_grasp=1,
                            sim_check=SimCheck(candidates=2, trials=1, simulator="geometry")
                            ).with_recovery(steps=10, restarts=3)
    pipe = TransferPipeline(checkpoint=ckpt, config=config)
    result = pipe.run(template_grasp_file("shadowhand"), target_mesh, DEMO_TASK, hand="shadowhand",
                      template_object=template_mesh, num=2)
    assert result.poses.shape[0] == 2 and result.timings["check"] > 0
    assert result.settings["selection"] == "sim" and result.settings["sim_check"]["candidates"] == 2
    for row in result.metrics:
        check = row["sim_check"]
        assert check["simulator"] == "geometry" and check["checked"] == 2 and len(check["rates"]) == 2
        assert check["rate"] == max(check["rates"]) and 0 <= check["score_rank"] < 2
        assert row["candidates"] == 3
    rates = result.ranking.checked_rates  # (G, K): the 2 best-scoring of 3 checked, the third not
    assert rates.shape == (2, 3) and (~torch.isnan(rates)).sum(1).tolist() == [2, 2]
    assert torch.isnan(rates.gather(1, result.ranking.scores.argmax(1, keepdim=True))).all()
    cloud = tmp_path / "cloud.npy"
    np.save(cloud, np.random.default_rng(0).normal(size=(512, 3)) * 0.04)
    with pytest.raises(TransferError, match="point cloud"):
        pipe.run(template_grasp_file("shadowhand"), cloud, DEMO_TASK, template_object=template_mesh, num=1)


def test_label_candidates_simulates_every_candidate(tmp_path):
    """The fitting data of a selection model: every one of the K candidates of each grasp
    has a held share in [0, 1], its features, and the ``physics`` score, whose gate ranks
    candidates beyond it last."""
    import numpy as np

    from cmt_core.diffusion import CascadedTransferModel, ModelConfig
    from cmt_core.diffusion.checkpoint import save_checkpoint
    from cmt_core.recovery.score import GATE_PENALTY, GATE_SPARE_MM
    from cmt_core.recovery.selection_model import FEATURE_NAMES
    from cmt_core.transfer import TransferConfig
    from cmt_core.transfer.assets import template_grasp_file
    from cmt_core.transfer.demo import DEMO_TASK, demo_objects
    from cmt_core.transfer.candidate_labels import label_candidates

    torch.manual_seed(0)
    ckpt = save_checkpoint(tmp_path / "tiny", CascadedTransferModel(ModelConfig.tiny()), step=0)
    template_mesh, target_mesh = demo_objects(tmp_path / "mugs")
    config = TransferConfig(num_points=256, samples_per_grasp=1).with_recovery(steps=10, restarts=3)
    out = label_candidates(template_grasp_file("shadowhand"), target_mesh, DEMO_TASK, "shadowhand", num=2,
                           trials=1, simulator="geometry", template_object=template_mesh, config=config,
                           checkpoint=ckpt)
    assert out["k"] == 3 and out["rates"].shape == (6,) and out["poses"].shape[0] == 6
    assert np.isfinite(out["rates"]).all() and ((out["rates"] >= 0) & (out["rates"] <= 1)).all()
    for name in FEATURE_NAMES:
        assert out[name].shape == (6,) and np.isfinite(out[name]).all(), name
    over = out["penetration_mm"] > config.max_penetration_mm - GATE_SPARE_MM
    assert np.allclose(out["physics"], out["energy"] + GATE_PENALTY * over)
