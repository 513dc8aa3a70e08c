"""How many candidates per returned grasp are worth recovering: the held share of the pick
against the budget K, from candidates that were all simulated.

    python benchmarks/selection_budget.py --work DIR [DIR ...] [--hands shadowhand inspire mano]
        [--match GLOB] [--ks 2 4 6 8 12] [--refit] [--out benchmarks/results/selection_budget]

Each ``--work`` folder holds labelled candidates as ``benchmarks/selection_auc.py --work`` and
``scripts/fit_selection_model.py --work`` keep them: one ``.npz`` per (object, hand) with
every candidate's selection features and its held share in SAPIEN lift trials
(:func:`cmt_core.transfer.candidate_labels.label_candidates`). A file belongs to the hand its
name starts or ends with.

The candidates of one file (one template, one object, one hand) are a pool of exchangeable
draws: for a budget of K, a grasp's candidates are K of them at random, and the rule keeps the
one it scores best. The held share of that pick is computed exactly, not sampled: with the
pool sorted best first, the candidate of rank r is the pick of a random K-subset with
probability C(n-1-r, K-1) / C(n, K). (The pipeline's K candidates of one grasp share their
map samples, so the pool is a slightly more varied draw than one grasp's.)

Rules: ``learned`` (the penetration gate, then the hand's shipped selection model; with
``--refit``, a model fitted on the hand's other files, for the training mugs the shipped model
saw) and ``physics`` (the gate, then the energy), beside a random pick (the pool's held share)
and the best possible pick (any held among K, expected).
"""

from __future__ import annotations

import argparse
import shlex
import sys
from math import comb
from pathlib import Path

import numpy as np
import torch

from cmt_core.recovery.score import CandidateFeatures, selection_score
from cmt_core.recovery.selection_model import DEFAULT_FEATURES, SelectionModel, fit_selection_model, \
    shipped_selection_model

HANDS = ("shadowhand", "inspire", "mano")
KS = (2, 4, 6, 8, 12)


def pick_share(score: np.ndarray, held: np.ndarray, k: int) -> float:
    """Expected held share of the best-scoring (lowest) candidate of a random ``k``-subset of
    the pool (``score``, ``held``: (n,))."""
    n = len(score)
    if not 1 <= k <= n:
        raise ValueError(f"a budget of {k} needs 1..{n} candidates in the pool")
    ranked = np.asarray(held, dtype=np.float64)[np.argsort(score, kind="stable")]
    weights = np.array([comb(n - 1 - r, k - 1) for r in range(n)], dtype=np.float64) / comb(n, k)
    return float(weights @ ranked)


def any_held_share(held: np.ndarray, k: int) -> float:
    """Expected share of random ``k``-subsets with at least one held candidate."""
    n, m = len(held), int(np.sum(held))
    return 1.0 - comb(n - m, k) / comb(n, k)


def learned_score(d: dict, hand: str, model: SelectionModel) -> np.ndarray:
    """The ``learned`` rule's (n,) score of a file's candidates under ``model``."""
    return selection_score(CandidateFeatures.from_arrays(d), torch.as_tensor(d["energy"]), rule="learned", hand=hand,
                           model=model).numpy()


def physics_score(d: dict) -> np.ndarray:
    """The ``physics`` rule's (n,) score of a file's candidates."""
    return selection_score(CandidateFeatures.from_arrays(d), torch.as_tensor(d["energy"]), rule="physics").numpy()


def hand_files(folders: list[Path], hand: str, match: str = "*.npz") -> list[Path]:
    """The labelled-candidate files of ``hand`` in ``folders`` that ``match`` (a glob, in which
    ``{hand}`` stands for the hand's name): named ``<hand>_*.npz`` or ``*_<hand>.npz``."""
    out = []
    for folder in folders:
        for path in sorted(folder.glob(match.replace("{hand}", hand))):
            if path.stem.startswith(f"{hand}_") or path.stem.endswith(f"_{hand}"):
                out.append(path)
    return out


def budget_rows(files: list[Path], hand: str, ks, refit: bool) -> list[dict]:
    """One row per rule: mean over files of the expected held share of the pick per K."""
    data = [dict(np.load(p)) for p in files]
    for p, d in zip(files, data):
        if min(ks) < 1 or max(ks) > len(d["rates"]):
            raise SystemExit(f"{p} holds {len(d['rates'])} candidates; budgets must be 1..{len(d['rates'])}")
    shipped = shipped_selection_model(hand)
    scores = {"learned": [], "physics": [physics_score(d) for d in data]}
    for i, d in enumerate(data):
        if refit:
            rest = [e for j, e in enumerate(data) if j != i]
            if not rest:
                raise SystemExit(f"--refit needs two or more files of {hand}")
            names = shipped.features if shipped is not None else DEFAULT_FEATURES
            x = np.concatenate([np.stack([e[n] for n in names], axis=1) for e in rest])
            y = np.concatenate([e["rates"] > 0.5 for e in rest])
            model = fit_selection_model(hand, x, y, names)
        elif shipped is None:
            scores.pop("learned", None)
            break
        else:
            model = shipped
        scores["learned"].append(learned_score(d, hand, model))
    held = [d["rates"] > 0.5 for d in data]
    rows = []
    for rule, per_file in scores.items():
        rows.append({"rule": rule, **{k: float(np.mean([pick_share(s, h, k) for s, h in zip(per_file, held)])) for k in ks}})
    rows.append({"rule": "random", **{k: float(np.mean([h.mean() for h in held])) for k in ks}})
    rows.append({"rule": "any held", **{k: float(np.mean([any_held_share(h, k) for h in held])) for k in ks}})
    return rows


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter,
                                epilog="example:\n  python benchmarks/selection_auc.py --reference ../ref --work auc_work\n"
                                       "  python benchmarks/selection_budget.py --work auc_work")
    p.add_argument("--work", type=Path, nargs="+", required=True, help="folders of labelled candidates (.npz)")
    p.add_argument("--hands", nargs="+", default=list(HANDS))
    p.add_argument("--match", default="*.npz", help="only files whose name matches this glob; {hand} stands for the hand (default *.npz; "
                        "e.g. '{hand}_1??.npz' for the fit script's handle-template files)")
    p.add_argument("--ks", type=int, nargs="+", default=list(KS), help="budgets K (candidates per grasp)")
    p.add_argument("--refit", action="store_true",
                   help="score each file with a model fitted on the hand's other files (leave one object out)")
    p.add_argument("--out", type=Path, default=None, help="write OUT.md with the table")
    args = p.parse_args(argv)
    for folder in args.work:
        if not folder.is_dir():
            raise SystemExit(f"{folder} is not a folder of labelled candidates")
    lines = ["| hand | objects | candidates | rule | " + " | ".join(f"K = {k}" for k in args.ks) + " |",
             "|---|---|---|---|" + "---|" * len(args.ks)]
    for hand in args.hands:
        files = hand_files(args.work, hand, args.match)
        if not files:
            print(f"{hand}: no labelled candidates in {', '.join(map(str, args.work))}", file=sys.stderr)
            continue
        n = sum(len(np.load(f)["rates"]) for f in files)
        for row in budget_rows(files, hand, args.ks, args.refit):
            lines.append(f"| {hand} | {len(files)} | {n} | {row['rule']} | "
                         + " | ".join(f"{row[k]:.3f}" for k in args.ks) + " |")
    table = "\n".join(lines)
    print(table)
    if args.out is not None:
        from cmt_core.io import atomic_write_text

        given = list(sys.argv[1:] if argv is None else argv)
        if "--out" in given:  # the table's command, without where it was written
            i = given.index("--out")
            del given[i:i + 2]
        cmd = "python benchmarks/selection_budget.py " + " ".join(shlex.quote(a) for a in given)
        atomic_write_text(args.out.with_suffix(".md"), f"Held share of the pick against K (`{cmd}`):\n\n{table}\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
