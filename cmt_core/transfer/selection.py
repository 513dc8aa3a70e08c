"""Choosing the returned grasps among the recovered candidates.

Each returned grasp has ``samples`` map samples, each recovered from ``restarts`` starts:
K = samples × restarts candidates, ranked by :func:`cmt_core.recovery.score.selection_score`
on their final poses. The chosen candidate's score, its features, how its restart started
and whether it was recovered from contact alone are kept for the grasp file.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from ..recovery.recover import INIT_KINDS, RecoveryResult
from ..recovery.score import candidate_features, selection_score


@dataclass
class Selection:
    """The chosen candidate of each returned grasp."""

    poses: Tensor  #: (G, 9 + D)
    sample_rows: Tensor  #: (G,) int64, the map sample (row of the recovery batch) each came from
    scores: Tensor  #: (G, K) every candidate's score, lower is better
    info: list[dict]  #: per grasp, JSON-ready: score, features, K, init path, contact-only


def select_candidates(hand, rec: RecoveryResult, points: Tensor, normals: Tensor, object_sdf, grasps: int,
                      samples: int, *, rule: str = "physics", max_penetration_mm: float = 5.0) -> Selection:
    """The best of ``samples × restarts`` candidates for each of ``grasps`` returned grasps.

    ``rec`` holds ``grasps × samples`` rows (sample j serves grasp j // samples), each with
    its restarts' final poses (``rec.candidates``)."""
    rows, restarts, width = rec.candidates.shape
    if rows != grasps * samples:
        raise ValueError(f"{rows} recovered rows for {grasps} grasps × {samples} samples")
    flat = rec.candidates.reshape(rows * restarts, width)
    feats = candidate_features(hand, flat, points, normals, object_sdf)
    energy = rec.all_energy.reshape(-1)
    score = selection_score(feats, energy, rule=rule, max_penetration_mm=max_penetration_mm)
    k = samples * restarts
    best = score.reshape(grasps, k).argmin(-1)  # (G,)
    flat_index = torch.arange(grasps, device=best.device) * k + best
    sample_rows = flat_index // restarts
    restart = flat_index % restarts
    kinds = rec.candidate_init.reshape(-1)[flat_index] if rec.candidate_init is not None else None
    contact_only = rec.contact_only[sample_rows] if rec.contact_only is not None else None
    info = []
    for g in range(grasps):
        i = int(flat_index[g])
        info.append({
            "energy": float(energy[i]),
            "selection_score": float(score[i]),
            "selection_rule": rule,
            "candidates": k,
            "candidate_rank_energy": int((energy.reshape(grasps, k)[g] < energy[i]).sum()),
            "init": INIT_KINDS[int(kinds[g])] if kinds is not None else "unknown",
            "contact_only": bool(contact_only[g]) if contact_only is not None else False,
            "candidate_closure": float(feats.closure[i]),
            "candidate_near_parts": int(feats.near_parts[i]),
        })
    return Selection(flat[flat_index], sample_rows, score.reshape(grasps, k), info)


__all__ = ["Selection", "select_candidates"]
