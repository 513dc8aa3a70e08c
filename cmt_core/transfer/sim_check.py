"""A short physics check among each grasp's best candidates (``selection="sim"``).

The selection score ranks a returned grasp's K candidates without a simulator
(:mod:`cmt_core.transfer.selection`). Nearly every grasp has a candidate that holds, and the
score does not always find it; where simulation time is cheaper than a dropped grasp, the
``sim`` selection simulates the ``candidates`` best-scoring candidates of each grasp with a
short protocol run (``trials`` trials) and keeps the one held in most trials, the better
score breaking ties. All checked candidates run in one batch; the pipeline seeds the
check's trials apart from a later ``--simulate`` run's (its seed + 1).

This is a user option, not part of the method: a grasp chosen by a simulator's verdict and
then judged by the same simulator is expected to do better, so success measured that way
is reported apart from success of the score alone.
"""

from __future__ import annotations

import math

import torch

from .config import SimCheck
from .selection import Selection, choose


def check_by_simulation(registry, hand, selection: Selection, mesh, check: SimCheck, *, seed: int = 0,
                        workers: int = 1, progress: bool = False) -> Selection:
    """Choose again among ``selection``'s ranked candidates by a short simulation on ``mesh``
    (the object in the frame the candidates were recovered in). Each grasp's info gains
    ``sim_check``: the simulator, trials, candidates checked, each one's held share (best
    score first) and the chosen one's."""
    from .stages import simulate_grasps

    ranking = selection.ranking
    if ranking is None:
        raise ValueError("the simulation check needs the ranked candidates (a Selection from select_candidates)")
    g_count, k = ranking.grasps, ranking.per_grasp
    m = min(check.candidates, k)
    order = ranking.scores.argsort(dim=-1, stable=True)[:, :m]  # (G, m), best score first
    rows = torch.arange(g_count)[:, None]
    poses = ranking.candidates[rows, order].reshape(g_count * m, -1)
    results, name = simulate_grasps(registry, hand, poses, mesh, simulator=check.simulator, protocol=check.protocol,
                                    trials=check.trials, workers=workers, seed=seed, progress=progress)
    rate = torch.tensor([float(r.success_rate) for r in results], dtype=torch.float64).reshape(g_count, m)
    # argmax returns the first maximum: the best-scoring of the candidates held most often
    pick = rate.argmax(-1)
    checked = torch.full((g_count, k), math.nan, dtype=torch.float64)
    checked[rows, order] = rate
    ranking.checked_rates = checked
    out = choose(ranking, order[torch.arange(g_count), pick])
    for g, info in enumerate(out.info):
        info["sim_check"] = {
            "simulator": name, "protocol": check.protocol, "trials": check.trials, "checked": m,
            "rates": [round(float(r), 4) for r in rate[g]], "rate": round(float(rate[g, pick[g]]), 4),
            "score_rank": int(pick[g]),
        }
    return out


__all__ = ["SimCheck", "check_by_simulation"]
