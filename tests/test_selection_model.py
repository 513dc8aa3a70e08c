"""The learned selection rule: the logistic fit, model files, and how the rule ranks."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from repo_scripts import load_script

from cmt_core.plugins import build_registry
from cmt_core.recovery.score import GATE_SPARE_MM, CandidateFeatures, resolved_rule, selection_score
from cmt_core.recovery.selection_model import (
    FEATURE_NAMES,
    MODELS_DIR,
    SelectionModel,
    SelectionModelError,
    auc,
    fit_selection_model,
    load_selection_model,
    shipped_selection_model,
)


def _features(n: int, rng) -> CandidateFeatures:
    return CandidateFeatures(torch.as_tensor(rng.uniform(0, 3, n)), torch.as_tensor(rng.integers(0, 10, n)),
                             torch.as_tensor(rng.integers(0, 16, n)), torch.as_tensor(rng.uniform(0, 0.2, n)))


def test_fit_recovers_which_way_a_feature_points():
    """Labels that depend on closure (low: held) and energy (low: held) give negative
    weights to both, and the fit separates held from dropped well."""
    rng = np.random.default_rng(0)
    x = rng.normal(size=(600, len(FEATURE_NAMES)))
    names = list(FEATURE_NAMES)
    logit = -2.0 * x[:, names.index("closure")] - 1.0 * x[:, names.index("energy")]
    held = rng.uniform(size=600) < 1 / (1 + np.exp(-logit))
    model = fit_selection_model("toy", x * 3 + 1, held, names)
    w = dict(zip(names, model.weights))
    assert w["closure"] < -1.0 and w["energy"] < -0.4
    assert abs(w["contact_parts"]) < 0.4
    z = ((x * 3 + 1) - np.array(model.mean)) / np.array(model.std) @ np.array(model.weights) + model.bias
    assert auc(z, held) > 0.8
    assert auc(-z, held) < 0.2 and np.isnan(auc(z, np.ones(600, dtype=bool)))


def test_model_file_round_trip_and_refusals(tmp_path):
    rng = np.random.default_rng(1)
    model = fit_selection_model("toy", rng.normal(size=(50, 2)), rng.uniform(size=50) < 0.5, ["closure", "energy"],
                                trained_on={"objects": "test"})
    back = load_selection_model(model.save(tmp_path / "toy.json"))
    assert back == model
    data = model.to_dict()
    for change, words in ((dict(format="other"), "not a cmt selection model"),
                          (dict(features=["closure", "wrist_angle"]), "unknown feature 'wrist_angle'"),
                          (dict(weights=[1.0]), "one entry per feature"),
                          (dict(std=[0.0, 1.0]), "std above 0")):
        bad = tmp_path / "bad.json"
        bad.write_text(json.dumps({**data, **change}))
        with pytest.raises(SelectionModelError, match=words):
            load_selection_model(bad)
    (tmp_path / "broken.json").write_text("{not json")
    with pytest.raises(SelectionModelError, match="broken.json: cannot read"):
        load_selection_model(tmp_path / "broken.json")


def test_learned_rule_ranks_by_the_model_within_the_gate(monkeypatch):
    """Within the gate a candidate with lower closure (the toy model's held direction) ranks
    first whatever its energy; beyond the gate it ranks last; a hand without a model is
    ranked by the physics rule."""
    import cmt_core.recovery.selection_model as sm

    toy = SelectionModel("toy", ("closure",), (0.0,), (1.0,), (-5.0,), 0.0, {})
    monkeypatch.setattr(sm, "shipped_selection_model", lambda hand: toy if hand == "toy" else None)
    feats = CandidateFeatures(torch.tensor([0.0, 0.0, 5.0 - GATE_SPARE_MM + 0.5]), torch.tensor([3, 3, 3]),
                              torch.tensor([5, 5, 5]), torch.tensor([0.10, 0.01, 0.0]))
    energy = torch.tensor([1.0, 9.0, 0.5])
    learned = selection_score(feats, energy, rule="learned", hand="toy")
    assert learned.argsort().tolist() == [1, 0, 2]
    physics = selection_score(feats, energy, rule="physics")
    assert physics.argsort().tolist() == [0, 1, 2]
    assert torch.equal(selection_score(feats, energy, rule="learned", hand="no_model"), physics)
    assert resolved_rule("learned", "toy") == "learned" and resolved_rule("learned", "no_model") == "physics"
    with pytest.raises(ValueError, match="unknown selection rule"):
        selection_score(feats, energy, rule="best")


def test_features_read_from_a_table_of_arrays():
    """``CandidateFeatures.from_arrays`` takes the features a labelled-candidates file holds
    and leaves its other arrays out."""
    rng = np.random.default_rng(6)
    table = {name: rng.normal(size=5) for name in FEATURE_NAMES} | {"rates": rng.uniform(size=5), "k": np.array(5)}
    feats = CandidateFeatures.from_arrays(table)
    got = feats.as_dict()
    assert set(got) == set(FEATURE_NAMES) - {"energy"}
    assert all(np.allclose(got[k].numpy(), table[k]) for k in got)
    core = CandidateFeatures.from_arrays({k: table[k] for k in ("penetration_mm", "contact_parts", "near_parts", "closure")})
    assert core.thumb_gap_mm is None and core.closure.shape == (5,)


def test_a_given_model_ranks_in_place_of_the_shipped_one():
    """``selection_score(model=...)`` scores with that model under the learned rule (the gate
    still first) and is ignored by the other rules."""
    toy = SelectionModel("toy", ("closure",), (0.0,), (1.0,), (5.0,), 0.0, {})  # held: high closure
    feats = CandidateFeatures(torch.tensor([0.0, 0.0, 5.0]), torch.tensor([3, 3, 3]),
                              torch.tensor([5, 5, 5]), torch.tensor([0.01, 0.10, 0.20]))
    energy = torch.tensor([1.0, 9.0, 0.5])
    learned = selection_score(feats, energy, rule="learned", hand="shadowhand", model=toy)
    assert learned.argsort().tolist() == [1, 0, 2]
    physics = selection_score(feats, energy, rule="physics", model=toy)
    assert torch.equal(physics, selection_score(feats, energy, rule="physics"))


def _budget_script():
    return load_script("benchmarks/selection_budget.py")


def test_budget_pick_share_is_the_mean_over_every_subset():
    """``benchmarks/selection_budget.py``'s exact held share of the pick and of any held
    among K equal the means over every K-subset of a small pool."""
    import itertools

    script = _budget_script()
    rng = np.random.default_rng(5)
    score, held = rng.normal(size=9), rng.uniform(size=9) < 0.4
    for k in (1, 3, 9):
        subsets = list(itertools.combinations(range(9), k))
        brute = np.mean([held[list(c)][np.argmin(score[list(c)])] for c in subsets])
        anyheld = np.mean([held[list(c)].any() for c in subsets])
        assert script.pick_share(score, held, k) == pytest.approx(brute)
        assert script.any_held_share(held, k) == pytest.approx(anyheld)
    assert script.pick_share(score, held, 1) == pytest.approx(held.mean())
    with pytest.raises(ValueError, match="needs 1..9"):
        script.pick_share(score, held, 10)


def test_budget_rows_read_labelled_candidates(tmp_path):
    """On labelled candidates whose labels follow closure, the refitted learned rule's pick
    improves with K and beats a random pick; any held grows towards 1."""
    script = _budget_script()
    rng = np.random.default_rng(4)
    for seed in (101, 102, 103):
        n = 96
        cols = {name: rng.normal(size=n) for name in FEATURE_NAMES}
        cols["penetration_mm"] = np.abs(cols["penetration_mm"])
        rates = (rng.uniform(size=n) < 1 / (1 + np.exp(3 * cols["closure"]))).astype(float)
        np.savez(tmp_path / f"toyhand_{seed}.npz", rates=rates, k=np.array(6), **cols)
    files = script.hand_files([tmp_path], "toyhand")
    assert len(files) == 3 and script.hand_files([tmp_path], "toy") == []
    rows = {r["rule"]: r for r in script.budget_rows(files, "toyhand", (2, 6, 12), refit=True)}
    assert set(rows) == {"learned", "physics", "random", "any held"}
    assert rows["learned"][2] < rows["learned"][6] < rows["learned"][12]
    assert rows["learned"][6] > rows["random"][6] + 0.2
    assert rows["any held"][2] < rows["any held"][12] <= 1.0


@pytest.mark.parametrize("path", sorted(MODELS_DIR.glob("*.json")), ids=lambda p: p.stem)
def test_shipped_models_are_usable(path):
    """Every shipped model loads, names a registered hand and known features, records how
    it was trained, and scores real features to finite numbers."""
    model = load_selection_model(path)
    assert model.hand == path.stem and model.hand in build_registry().hand_names()
    assert shipped_selection_model(model.hand) == model
    loo = model.trained_on["leave_one_object_out"]
    assert {"auc_model", "auc_physics", "pick_model", "pick_physics"} <= set(loo)
    assert model.trained_on["candidates"] >= 96 and 0 < model.trained_on["held"] < model.trained_on["candidates"]
    rng = np.random.default_rng(2)
    z = model.logit(_features(8, rng), torch.as_tensor(rng.uniform(0, 5, 8)))
    assert z.shape == (8,) and torch.isfinite(z).all()


def test_fit_script_leaves_one_mug_out(tmp_path):
    """``scripts/fit_selection_model.py``'s figures: candidates collected per (task, mug) are
    grouped by mug, and a model of labels that follow closure beats a score that is noise,
    both in AUC and in the held share of its per-grasp pick."""
    from cmt_core.recovery.selection_model import DEFAULT_FEATURES

    script = load_script("scripts/fit_selection_model.py")
    rng = np.random.default_rng(3)
    k, files = 6, []
    for i, seed in enumerate((101, 101, 102, 103)):  # two tasks on mug 101
        n = 16 * k
        cols = {name: rng.normal(size=n) for name in FEATURE_NAMES}
        rates = (rng.uniform(size=n) < 1 / (1 + np.exp(3 * cols["closure"]))).astype(float)
        f = tmp_path / f"h_{i}.npz"
        np.savez(f, rates=rates, physics=rng.normal(size=n), k=np.array(k), **cols)
        files.append((f, seed))
    x, held, obj, physics, kk = script.load(files, list(DEFAULT_FEATURES))
    assert x.shape == (4 * 16 * k, len(DEFAULT_FEATURES)) and kk == k
    assert sorted(set(obj.tolist())) == [101, 102, 103] and (obj == 101).sum() == 2 * 16 * k
    loo = script.leave_one_out(x, held, obj, physics, k, 1.0, list(DEFAULT_FEATURES))
    assert loo["auc_model"] > 0.7 and abs(loo["auc_physics"] - 0.5) < 0.1
    assert loo["pick_model"] > loo["pick_physics"] and loo["any_held"] >= loo["pick_model"]
    with pytest.raises(SystemExit, match="collected without"):
        script.load(files, ["closure", "no_such_feature"])


def test_models_of_plugin_hands_are_found_through_the_environment(tmp_path, monkeypatch):
    """``$CMT_SELECTION_MODELS/<hand>.json`` is searched before the shipped models, a hand
    with no file anywhere has none, and a file that names another hand is refused."""
    from cmt_core.recovery.selection_model import MODELS_ENV, selection_model_path

    rng = np.random.default_rng(4)
    mine = fit_selection_model("shadowhand", rng.normal(size=(40, 2)), rng.uniform(size=40) < 0.5,
                               ["closure", "energy"])
    mine.save(tmp_path / "shadowhand.json")
    fit_selection_model("inspire", rng.normal(size=(40, 1)), rng.uniform(size=40) < 0.5, ["closure"]).save(
        tmp_path / "myhand.json")
    monkeypatch.setenv(MODELS_ENV, str(tmp_path))
    assert selection_model_path("shadowhand") == tmp_path / "shadowhand.json"
    assert shipped_selection_model("shadowhand") == mine
    assert selection_model_path("mano") == MODELS_DIR / "mano.json"  # not in the folder: the shipped one
    assert shipped_selection_model("no_such_hand") is None
    with pytest.raises(SelectionModelError, match="a selection model of 'inspire', not of 'myhand'"):
        shipped_selection_model("myhand")
    monkeypatch.delenv(MODELS_ENV)
    assert shipped_selection_model("shadowhand") == load_selection_model(MODELS_DIR / "shadowhand.json")
