"""Choosing the returned grasps among the recovered candidates.

Each returned grasp has ``samples`` map samples, each recovered from ``restarts`` starts:
K = samples × restarts candidates, ranked by :func:`cmt_core.recovery.score.selection_score`
on their final poses (:func:`rank_candidates`). The chosen candidate's score, its features,
how its restart started and whether it was recovered from contact alone are kept for the
grasp file (:func:`choose`). A later check (:mod:`cmt_core.transfer.sim_check`) may choose
again among the ranked candidates.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from ..recovery.recover import INIT_KINDS, RecoveryResult
from ..recovery.score import CandidateFeatures, candidate_features, resolved_rule, selection_score


@dataclass
class Ranking:
    """Every candidate of every returned grasp, scored."""

    candidates: Tensor  #: (G, K, 9 + D) final poses
    scores: Tensor  #: (G, K) selection score, lower is better
    energy: Tensor  #: (G, K) recovery energy
    features: CandidateFeatures  #: each (G·K,), candidate-major within a grasp
    restarts: int  #: restarts per map sample (candidate k of a grasp is sample k // restarts)
    rule: str  #: the score's rule, as applied (``learned`` reads ``physics`` for a hand without a model)
    init_kinds: Tensor | None = None  #: (G·K,) index into INIT_KINDS of each candidate's start
    contact_only: Tensor | None = None  #: (G·samples,) bool, per map sample
    #: (G, K) held share of each candidate in a simulation check, NaN where unchecked
    checked_rates: Tensor | None = None

    @property
    def grasps(self) -> int:
        return self.candidates.shape[0]

    @property
    def per_grasp(self) -> int:
        """K: candidates per returned grasp."""
        return self.candidates.shape[1]


@dataclass
class Selection:
    """The chosen candidate of each returned grasp."""

    poses: Tensor  #: (G, 9 + D)
    sample_rows: Tensor  #: (G,) int64, the map sample (row of the recovery batch) each came from
    scores: Tensor  #: (G, K) every candidate's score, lower is better
    info: list[dict]  #: per grasp, JSON-ready: score, features, K, init path, contact-only
    ranking: Ranking | None = None  #: what it was chosen from
    chosen: Tensor | None = None  #: (G,) int64, the chosen candidate of each grasp (0 … K − 1)


def rank_candidates(hand, rec: RecoveryResult, points: Tensor, normals: Tensor, object_sdf, grasps: int,
                    samples: int, *, rule: str = "physics", max_penetration_mm: float = 5.0) -> Ranking:
    """Score the ``samples × restarts`` candidates of each of ``grasps`` returned grasps.

    ``rec`` holds ``grasps × samples`` rows (sample j serves grasp j // samples), each with
    its restarts' final poses (``rec.candidates``); the object is given by its ``points`` and
    outward ``normals`` (N, 3) and its signed distance."""
    rows, restarts, width = rec.candidates.shape
    if rows != grasps * samples:
        raise ValueError(f"{rows} recovered rows for {grasps} grasps × {samples} samples")
    flat = rec.candidates.reshape(rows * restarts, width)
    feats = candidate_features(hand, flat, points, normals, object_sdf)
    energy = rec.all_energy.reshape(-1)
    rule = resolved_rule(rule, hand.name)
    score = selection_score(feats, energy, rule=rule, max_penetration_mm=max_penetration_mm, hand=hand.name)
    k = samples * restarts
    kinds = rec.candidate_init.reshape(-1) if rec.candidate_init is not None else None
    return Ranking(flat.reshape(grasps, k, width), score.reshape(grasps, k), energy.reshape(grasps, k), feats,
                   restarts, rule, init_kinds=kinds, contact_only=rec.contact_only)


def choose(ranking: Ranking, best: Tensor) -> Selection:
    """The :class:`Selection` of candidate ``best[g]`` (G,) for each grasp g of ``ranking``."""
    g_count, k = ranking.grasps, ranking.per_grasp
    best = best.to(torch.long)
    flat_index = torch.arange(g_count, device=best.device) * k + best
    sample_rows = flat_index // ranking.restarts
    energy, score = ranking.energy.reshape(-1), ranking.scores.reshape(-1)
    info = []
    for g in range(g_count):
        i = int(flat_index[g])
        kind = ranking.init_kinds[i] if ranking.init_kinds is not None else None
        info.append({
            "energy": float(energy[i]),
            "selection_score": float(score[i]),
            "selection_rule": ranking.rule,
            "candidates": k,
            "candidate_rank_energy": int((ranking.energy[g] < energy[i]).sum()),
            "init": INIT_KINDS[int(kind)] if kind is not None else "unknown",
            "contact_only": bool(ranking.contact_only[sample_rows[g]]) if ranking.contact_only is not None else False,
            "candidate_closure": float(ranking.features.closure[i]),
            "candidate_near_parts": int(ranking.features.near_parts[i]),
        })
    poses = ranking.candidates.reshape(g_count * k, -1)[flat_index]
    return Selection(poses, sample_rows, ranking.scores, info, ranking, best)


def select_candidates(hand, rec: RecoveryResult, points: Tensor, normals: Tensor, object_sdf, grasps: int,
                      samples: int, *, rule: str = "physics", max_penetration_mm: float = 5.0) -> Selection:
    """The best-scoring of ``samples × restarts`` candidates for each of ``grasps`` returned
    grasps (:func:`rank_candidates`, then :func:`choose`)."""
    ranking = rank_candidates(hand, rec, points, normals, object_sdf, grasps, samples, rule=rule,
                              max_penetration_mm=max_penetration_mm)
    return choose(ranking, ranking.scores.argmin(-1))


__all__ = ["Ranking", "Selection", "choose", "rank_candidates", "select_candidates"]
