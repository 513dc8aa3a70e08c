"""How well each selection rule predicts which candidates hold, on objects it was not fitted to.

    OMP_NUM_THREADS=1 python benchmarks/selection_auc.py --reference DIR [--objects 025_mug]
        [--hands shadowhand inspire mano] [--num 16] [--trials 3] [--work DIR]
        [--out benchmarks/results/selection_auc]

``--reference DIR`` is the folder holding ``objects/ycb`` (default ``$CMT_REFERENCE_DIR``).

For each YCB object and hand, the hand's shipped template of the object's task is
transferred onto the scan (``--num`` grasps, the pipeline's K candidates each) and *every*
candidate is lifted ``--trials`` times in SAPIEN; a candidate is held when it holds in most
trials. Each rule's score is then read against those outcomes: the AUC (0.5 is chance) of
the ``learned`` rule's selection model, of the ``physics`` score (penetration gate, then
energy) and of the energy alone, and the held share of the candidate each rule picks per
grasp, beside a random pick and the share of grasps with any held candidate. The selection
models were fitted on generated mugs only, so every row here is held out. Each finished
(object, hand) is kept in ``--work``, so an interrupted run resumes.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

from cmt_core.recovery.score import CandidateFeatures, selection_score
from cmt_core.recovery.selection_model import auc, shipped_selection_model

HANDS = ("shadowhand", "inspire", "mano")
#: object → (shipped template task, task text)
OBJECTS = {
    "025_mug": ("hold_handle", "hold the mug by its handle"),
    "065-a_cups": ("wrap_body", "wrap your hand around the mug body"),
    "005_tomato_soup_can": ("wrap_body", "wrap your hand around the mug body"),
}


def labelled(hand: str, obj: str, ycb: Path, work: Path, *, num: int, trials: int) -> dict | None:
    """The simulated candidates of ``hand`` on ``obj`` (read from ``work`` when kept), or None
    when the hand has no template of the object's task."""
    from cmt_core.io import atomic_write
    from cmt_core.transfer.assets import template_grasp_file
    from cmt_core.transfer.candidate_labels import label_candidates

    slug, task = OBJECTS[obj]
    dst = work / f"{obj}_{hand}.npz"
    if not dst.is_file():
        template = template_grasp_file(hand, slug)
        if template is None:
            return None
        arrays = label_candidates(template, ycb / obj / "nontextured.stl", task, hand, num=num, trials=trials,
                                  simulator="sapien")
        atomic_write(dst, lambda fh: np.savez(fh, **arrays))
    return dict(np.load(dst))


def figures(d: dict, hand: str) -> dict:
    """AUCs and per-grasp pick shares of the three rules on one (object, hand)."""
    held = d["rates"] > 0.5
    k = int(d["k"])
    model = shipped_selection_model(hand)
    if model is not None:
        logit = model.logit_of_matrix(np.stack([d[name] for name in model.features], axis=1))
        feats = CandidateFeatures.from_arrays(d)
        learned = selection_score(feats, torch.as_tensor(d["energy"]), rule="learned", hand=hand).numpy()
    else:
        logit = learned = None
    rows = np.arange(len(held) // k)
    h = held.reshape(-1, k)

    def pick(score):
        return float(h[rows, score.reshape(-1, k).argmin(1)].mean())

    return {
        "candidates": int(len(held)), "held": int(held.sum()),
        "auc_learned": auc(logit, held) if logit is not None else float("nan"),
        "auc_physics": auc(-d["physics"], held), "auc_energy": auc(-d["energy"], held),
        "pick_learned": pick(learned) if learned is not None else float("nan"),
        "pick_physics": pick(d["physics"]), "pick_energy": pick(d["energy"]),
        "pick_random": float(h.mean()), "any_held": float(h.any(1).mean()), "grasps": int(len(rows)),
    }


def table(results: dict) -> str:
    lines = ["| object | hand | candidates held | AUC learned | AUC physics | AUC energy | pick learned | "
             "pick physics | pick energy | random pick | any held |", "|" + "---|" * 11]

    def f(v):
        return "–" if np.isnan(v) else f"{v:.2f}"

    for (obj, hand), r in results.items():
        g = r["grasps"]
        lines.append(f"| {obj} | {hand} | {r['held']}/{r['candidates']} | {f(r['auc_learned'])} | "
                     f"{f(r['auc_physics'])} | {f(r['auc_energy'])} | " +
                     " | ".join("–" if np.isnan(r[key]) else f"{round(r[key] * g)}/{g}"
                                for key in ("pick_learned", "pick_physics", "pick_energy")) +
                     f" | {r['pick_random'] * g:.1f}/{g} | {round(r['any_held'] * g)}/{g} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--reference", help="folder holding objects/ycb (default $CMT_REFERENCE_DIR)")
    p.add_argument("--ycb", help="the YCB folder itself")
    p.add_argument("--objects", nargs="+", default=["025_mug"], choices=sorted(OBJECTS))
    p.add_argument("--hands", nargs="+", default=list(HANDS))
    p.add_argument("--num", type=int, default=16, help="grasps per (object, hand) (default 16)")
    p.add_argument("--trials", type=int, default=3, help="lift trials per candidate (default 3)")
    p.add_argument("--work", type=Path, default=Path("selection_auc_work"), help="simulated candidates (resumable)")
    p.add_argument("--out", type=Path, default=Path("benchmarks/results/selection_auc"))
    args = p.parse_args(argv)
    from cmt_core.bench.data import ycb_root
    from cmt_core.io import atomic_write_text

    ycb = ycb_root(args.ycb, args.reference)
    if ycb is None or not ycb.is_dir():
        print(f"selection_auc: no YCB scans {'at ' + str(ycb) if ycb else 'named'}: pass --reference DIR "
              "(the folder holding objects/ycb), --ycb DIR, or set CMT_REFERENCE_DIR", file=sys.stderr)
        return 1
    args.work.mkdir(parents=True, exist_ok=True)
    results = {}
    for obj in args.objects:
        for hand in args.hands:
            d = labelled(hand, obj, ycb, args.work, num=args.num, trials=args.trials)
            if d is None:
                print(f"{obj} / {hand}: no shipped template of {OBJECTS[obj][0]!r}; skipped", flush=True)
                continue
            results[(obj, hand)] = figures(d, hand)
            print(f"{obj} / {hand}: {results[(obj, hand)]}", flush=True)
    text = (f"Every candidate of {args.num} transfers per row (the hand's own shipped template; K candidates "
            f"each) lifted {args.trials} times in SAPIEN, held in most trials; picks are per grasp, by each "
            "rule's score.\n\n" + table(results) + "\n")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(args.out.with_suffix(".md"), text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
