"""A learned selection score: how likely a recovered candidate is to hold, per hand.

The ``physics`` rule ranks a grasp's candidates by the recovery energy once they pass the
penetration gate; for some hands the energy barely tells held from dropped candidates. The
``learned`` rule ranks them by a logistic model of the candidate's features
(:class:`~cmt_core.recovery.score.CandidateFeatures` and the energy) fitted, per hand, to
lift-test outcomes of candidates recovered on generated training objects (never the objects
it is measured on). The gate still comes first.

A model file (JSON, one per hand, ``cmt_core/assets/selection/<hand>.json``)::

    {"format": "cmt-selection-model", "version": 1, "hand": "inspire",
     "features": ["closure", "energy", ...],      # names read by :func:`feature_matrix`
     "mean": [...], "std": [...],                  # standardisation of each feature
     "weights": [...], "bias": b,                  # logit = w · (x − mean) / std + b
     "trained_on": {...}}                          # provenance: objects, trials, counts, AUC

``python scripts/fit_selection_model.py`` regenerates the shipped files. A hand added as a
plugin finds its model in the folder ``$CMT_SELECTION_MODELS`` names (searched before the
shipped ones); a hand without a file is ranked by the ``physics`` rule.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
import torch
from torch import Tensor

FORMAT = "cmt-selection-model"
#: where the shipped per-hand models live
MODELS_DIR = Path(__file__).resolve().parents[1] / "assets" / "selection"
#: environment variable naming a folder of further ``<hand>.json`` models, searched first
MODELS_ENV = "CMT_SELECTION_MODELS"
#: the candidate features a model may read: the energy and every
#: :class:`~cmt_core.recovery.score.CandidateFeatures` field
FEATURE_NAMES = ("closure", "energy", "penetration_mm", "contact_parts", "near_parts", "hand_in_object_mm",
                 "object_in_hand_mm", "thumb_gap_mm", "palm_gap_mm", "fingers_near", "touching", "contact_offset")
#: the features ``scripts/fit_selection_model.py`` fits by default
DEFAULT_FEATURES = FEATURE_NAMES[:5]


class SelectionModelError(ValueError):
    """A selection model file that cannot be used."""


def feature_matrix(features, energy: Tensor, names) -> Tensor:
    """(B, F) float64 matrix of the named features of B candidates
    (:class:`~cmt_core.recovery.score.CandidateFeatures` and (B,) energies)."""
    cols = []
    for name in names:
        if name == "energy":
            cols.append(energy)
        elif name in FEATURE_NAMES:
            value = getattr(features, name)
            if value is None:
                raise SelectionModelError(f"selection feature {name!r} was not computed for these candidates")
            cols.append(value)
        else:
            raise SelectionModelError(f"unknown selection feature {name!r}; known: {', '.join(FEATURE_NAMES)}")
    return torch.stack([c.detach().to(torch.float64).reshape(-1).cpu() for c in cols], dim=-1)


@dataclass(frozen=True)
class SelectionModel:
    """A fitted logistic model of P(held | features) for one hand."""

    hand: str
    features: tuple[str, ...]
    mean: tuple[float, ...]
    std: tuple[float, ...]
    weights: tuple[float, ...]
    bias: float
    trained_on: dict

    def __post_init__(self) -> None:
        n = len(self.features)
        if not n or any(len(v) != n for v in (self.mean, self.std, self.weights)):
            raise SelectionModelError(f"selection model for {self.hand!r}: features, mean, std and weights must "
                                      "have one entry per feature")
        values = (*self.mean, *self.std, *self.weights, self.bias)
        if not all(math.isfinite(v) for v in values) or any(s <= 0 for s in self.std):
            raise SelectionModelError(f"selection model for {self.hand!r}: values must be finite, std above 0")
        for name in self.features:
            if name not in FEATURE_NAMES:
                raise SelectionModelError(f"selection model for {self.hand!r}: unknown feature {name!r}")

    def logit(self, features, energy: Tensor) -> Tensor:
        """(B,) float64 log-odds that each candidate holds; higher is better."""
        return torch.from_numpy(self.logit_of_matrix(feature_matrix(features, energy, self.features).numpy()))

    def logit_of_matrix(self, x) -> np.ndarray:
        """(B,) log-odds of (B, F) raw feature values, columns in :attr:`features` order."""
        z = (np.asarray(x, dtype=np.float64) - np.array(self.mean)) / np.array(self.std)
        return z @ np.array(self.weights) + self.bias

    def to_dict(self) -> dict:
        return {"format": FORMAT, "version": 1, "hand": self.hand, "features": list(self.features),
                "mean": list(self.mean), "std": list(self.std), "weights": list(self.weights), "bias": self.bias,
                "trained_on": self.trained_on}

    @classmethod
    def from_dict(cls, data: dict, where: str = "selection model") -> "SelectionModel":
        if not isinstance(data, dict) or data.get("format") != FORMAT:
            raise SelectionModelError(f"{where}: not a cmt selection model (no format {FORMAT!r})")
        try:
            return cls(str(data["hand"]), tuple(data["features"]), tuple(float(v) for v in data["mean"]),
                       tuple(float(v) for v in data["std"]), tuple(float(v) for v in data["weights"]),
                       float(data["bias"]), dict(data.get("trained_on", {})))
        except SelectionModelError:
            raise
        except (KeyError, TypeError, ValueError) as exc:
            raise SelectionModelError(f"{where}: {exc}") from None

    def save(self, path: str | Path) -> Path:
        """Write the model as JSON, atomically."""
        from ..io import atomic_write_text

        path = Path(path)
        atomic_write_text(path, json.dumps(self.to_dict(), indent=1) + "\n")
        return path


def load_selection_model(path: str | Path) -> SelectionModel:
    """The model in a JSON file; :class:`SelectionModelError` names the file on any problem."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise SelectionModelError(f"{path}: cannot read the selection model ({exc})") from None
    return SelectionModel.from_dict(data, str(path))


def selection_model_path(hand: str) -> Path | None:
    """The model file of ``hand``: ``$CMT_SELECTION_MODELS/<hand>.json`` when that folder has
    one, else the shipped one; None when neither exists."""
    folders = [Path(os.environ[MODELS_ENV])] if os.environ.get(MODELS_ENV) else []
    for folder in folders + [MODELS_DIR]:
        path = folder / f"{hand}.json"
        if path.is_file():
            return path
    return None


def shipped_selection_model(hand: str) -> SelectionModel | None:
    """The model of ``hand`` (:func:`selection_model_path`), or None when it has none; a file
    whose ``hand`` is another is refused."""
    path = selection_model_path(hand)
    if path is None:
        return None
    model = _load_cached(str(path), path.stat().st_mtime_ns)
    if model.hand != hand:
        raise SelectionModelError(f"{path}: a selection model of {model.hand!r}, not of {hand!r}")
    return model


@lru_cache(maxsize=64)
def _load_cached(path: str, mtime_ns: int) -> SelectionModel:
    return load_selection_model(path)


def fit_logistic(x: np.ndarray, y: np.ndarray, l2: float = 1.0, iterations: int = 100) -> tuple[np.ndarray, float]:
    """Weights (F,) and bias of an L2-regularised logistic regression of (N,) 0/1 labels on
    (N, F) standardised features, by Newton's method."""
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    n, f = x.shape
    a = np.concatenate([x, np.ones((n, 1))], axis=1)
    reg = l2 * np.eye(f + 1)
    reg[-1, -1] = 0.0  # the bias is not shrunk
    theta = np.zeros(f + 1)
    for _ in range(iterations):
        p = 1.0 / (1.0 + np.exp(-(a @ theta)))
        grad = a.T @ (p - y) + reg @ theta
        hess = (a * (p * (1 - p))[:, None]).T @ a + reg + 1e-9 * np.eye(f + 1)
        step = np.linalg.solve(hess, grad)
        theta -= step
        if np.abs(step).max() < 1e-10:
            break
    return theta[:-1], float(theta[-1])


def fit_selection_model(hand: str, x: np.ndarray, held: np.ndarray, names, *, l2: float = 1.0,
                        trained_on: dict | None = None) -> SelectionModel:
    """A :class:`SelectionModel` of ``hand`` fitted to (N, F) raw features ``x`` (columns
    ``names``) and (N,) held labels."""
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 2 or x.shape[0] != len(held) or x.shape[1] != len(names):
        raise SelectionModelError(f"features {x.shape} do not match {len(held)} labels and {len(names)} names")
    mean, std = x.mean(0), x.std(0)
    std = np.where(std > 1e-9, std, 1.0)
    w, b = fit_logistic((x - mean) / std, np.asarray(held, dtype=bool), l2=l2)
    return SelectionModel(hand, tuple(names), tuple(mean.tolist()), tuple(std.tolist()), tuple(w.tolist()), b,
                          dict(trained_on or {}))


def auc(score: np.ndarray, held: np.ndarray) -> float:
    """Area under the ROC curve of ``score`` (higher: predicted held) against 0/1 ``held``;
    NaN without both classes."""
    score, held = np.asarray(score, dtype=np.float64), np.asarray(held, dtype=bool)
    pos, neg = score[held], score[~held]
    if not len(pos) or not len(neg):
        return float("nan")
    return float((pos[:, None] > neg[None]).mean() + 0.5 * (pos[:, None] == neg[None]).mean())


__all__ = ["DEFAULT_FEATURES", "FEATURE_NAMES", "MODELS_DIR", "MODELS_ENV", "SelectionModel", "SelectionModelError", "auc",
           "feature_matrix", "fit_logistic", "fit_selection_model", "load_selection_model", "selection_model_path",
           "shipped_selection_model"]
