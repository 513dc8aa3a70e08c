"""Fit the per-hand selection models of the ``learned`` selection rule.

    OMP_NUM_THREADS=1 python scripts/fit_selection_model.py [--hands shadowhand inspire mano]
        [--seeds 101 ... 108] [--trials 3] [--work selection_work] [--out cmt_core/assets/selection]

For each hand, each generated training mug (``--seeds``: seeds of the mug category, none of
them the demo's template or novel mug) and each ``--tasks`` task the hand has a shipped
template of (hold the handle, wrap the body), the template is transferred onto the mug (16
grasps, the pipeline's K candidates each), and *every* candidate is lifted in SAPIEN for
``--trials`` trials (the ``sim`` selection's check on all K). A candidate is labelled held
when it holds in most trials. Each (hand, task, mug) is written to ``--work`` as it finishes
(with every feature of :data:`cmt_core.recovery.selection_model.FEATURE_NAMES`), so an
interrupted run resumes. A logistic model of held on the ``--features`` of each candidate
is then fitted per hand and written to ``--out/<hand>.json`` with its provenance and its
leave-one-mug-out figures: AUC, and the held share of the candidate it would pick per grasp
against the ``physics`` rule's.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from cmt_core.recovery.selection_model import (  # noqa: E402
    DEFAULT_FEATURES,
    FEATURE_NAMES,
    MODELS_DIR,
    auc,
    fit_selection_model,
)

DEFAULT_SEEDS = tuple(range(101, 109))  #: eight generated training mugs
DEFAULT_TASKS = ("hold_handle",)  #: the shipped models: the handle template only
TASK_WORDS = {"hold_handle": "handle", "wrap_body": "body-wrap"}  #: how the provenance names a task


def collect(hand: str, seed: int, work: Path, task: str, *, num: int, trials: int, simulator: str,
            template_hand: str | None = None) -> Path | None:
    """Candidates of ``hand`` transferred from the ``task`` template of ``template_hand``
    (default: ``hand``'s own) onto generated mug ``seed``, with their features and held
    shares; None when there is no such template."""
    from cmt_core.data.categories import generate
    from cmt_core.data.tasks import find_task
    from cmt_core.io import atomic_write
    from cmt_core.transfer.assets import template_grasp_file
    from cmt_core.transfer.candidate_labels import label_candidates
    from cmt_core.transfer.demo import DEMO_CATEGORY, TARGET_SEED, TEMPLATE_SEED, demo_objects

    if seed in (TEMPLATE_SEED, TARGET_SEED):
        raise SystemExit(f"seed {seed} is the demo's own mug; train on other mugs")
    template = template_grasp_file(template_hand or hand, task)
    if template is None:
        return None
    dst = work / (f"{hand}_{seed}.npz" if task == "hold_handle" else f"{hand}_{task}_{seed}.npz")
    if dst.is_file():
        return dst
    template_mesh, _ = demo_objects(work / "objects")
    mesh = work / "objects" / f"{DEMO_CATEGORY}_{seed}.ply"
    if not mesh.is_file():
        generate(DEMO_CATEGORY, seed=seed).save(mesh)
    text = find_task(task, DEMO_CATEGORY).texts[0]
    arrays = label_candidates(template, mesh, text, hand, num=num, trials=trials, simulator=simulator,
                              template_object=template_mesh)
    atomic_write(dst, lambda fh: np.savez(fh, **arrays))
    print(f"{hand} {task} mug {seed}: {len(arrays['rates'])} candidates, held share "
          f"{np.mean(arrays['rates'] > 0.5):.2f}", flush=True)
    return dst


def load(files: list[tuple[Path, int]], names):
    """(X (N, F) of the ``names`` features, held (N,), mug seed of each (N,), physics score (N,),
    K) of ``files``, (path, mug seed) pairs."""
    xs, ys, objs, phys = [], [], [], []
    for path, seed in files:
        d = np.load(path)
        missing = [name for name in names if name not in d]
        if missing:
            raise SystemExit(f"{path} was collected without {', '.join(missing)}; collect again into a new --work")
        xs.append(np.stack([d[name] for name in names], axis=1))
        ys.append(d["rates"] > 0.5)
        objs.append(np.full(len(d["rates"]), seed))
        phys.append(d["physics"])
        k = int(d["k"])
    return np.concatenate(xs), np.concatenate(ys), np.concatenate(objs), np.concatenate(phys), k


def leave_one_out(x, held, obj, physics, k, l2, names):
    """Leave-one-mug-out, every task's candidates on that mug left out together: (AUC of the
    model, AUC of the physics rule, held share of the pick by the model, by the physics rule,
    at random, and of grasps with any held candidate)."""
    logits = np.zeros(len(held))
    for o in np.unique(obj):
        m = fit_selection_model("loo", x[obj != o], held[obj != o], names, l2=l2)
        logits[obj == o] = m.logit_of_matrix(x[obj == o])
    h, lg, ph = held.reshape(-1, k), logits.reshape(-1, k), physics.reshape(-1, k)
    rows = np.arange(len(h))
    return dict(auc_model=auc(logits, held), auc_physics=auc(-physics, held),
                pick_model=float(h[rows, lg.argmax(1)].mean()), pick_physics=float(h[rows, ph.argmin(1)].mean()),
                pick_random=float(h.mean()), any_held=float(h.any(1).mean()))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--hands", nargs="+", default=["shadowhand", "inspire", "mano"])
    p.add_argument("--seeds", nargs="+", type=int, default=list(DEFAULT_SEEDS), help="generated training mugs")
    p.add_argument("--tasks", nargs="+", default=list(DEFAULT_TASKS), metavar="TASK",
                   help=f"template tasks transferred onto each mug (default: {' '.join(DEFAULT_TASKS)}; a hand "
                        "without a task's template is fitted without it)")
    p.add_argument("--template-hand", metavar="HAND",
                   help="transfer this built-in hand's templates (default: each hand's own; a hand added as a "
                        "plugin has none: e.g. --template-hand shadowhand)")
    p.add_argument("--num", type=int, default=16, help="grasps per mug and task (default 16)")
    p.add_argument("--trials", type=int, default=3, help="lift trials per candidate (default 3)")
    p.add_argument("--simulator", default="sapien")
    p.add_argument("--l2", type=float, default=1.0, help="L2 penalty of the logistic fit (default 1)")
    p.add_argument("--features", nargs="+", default=list(DEFAULT_FEATURES), choices=FEATURE_NAMES, metavar="NAME",
                   help=f"features the model reads (default: {' '.join(DEFAULT_FEATURES)}; any of "
                        f"{' '.join(FEATURE_NAMES)})")
    p.add_argument("--work", type=Path, default=Path("selection_work"), help="collected candidates (resumable)")
    p.add_argument("--out", type=Path, default=MODELS_DIR)
    args = p.parse_args(argv)
    if len(args.seeds) < 2:
        p.error("--seeds needs at least two mugs (the figures leave one out)")
    args.work.mkdir(parents=True, exist_ok=True)
    for hand in args.hands:
        files, tasks = [], []
        for task in args.tasks:
            got = [(collect(hand, s, args.work, task, num=args.num, trials=args.trials, simulator=args.simulator,
                            template_hand=args.template_hand), s) for s in args.seeds]
            if got[0][0] is None:
                print(f"{hand}: no shipped {task!r} template; fitted without it", flush=True)
                continue
            files += got
            tasks.append(task)
        if not files:
            raise SystemExit(f"{hand} has no shipped template of {', '.join(args.tasks)}")
        x, held, obj, physics, k = load(files, args.features)
        loo = leave_one_out(x, held, obj, physics, k, args.l2, args.features)
        trained_on = {"objects": f"generated mugs, seeds {', '.join(map(str, args.seeds))}",
                      "template": f"the shipped {' and '.join(TASK_WORDS.get(t, t) for t in tasks)} "
                                  f"template{'s' if len(tasks) > 1 else ''} of {args.template_hand or hand}",
                      "grasps_per_object": args.num,
                      "candidates_per_grasp": k, "candidates": int(len(held)), "held": int(held.sum()),
                      "trials": args.trials, "simulator": args.simulator, "l2": args.l2,
                      "leave_one_object_out": {key: round(v, 4) for key, v in loo.items()}}
        model = fit_selection_model(hand, x, held, args.features, l2=args.l2, trained_on=trained_on)
        path = model.save(args.out / f"{hand}.json")
        print(f"{hand}: {len(held)} candidates, held {held.mean():.2f}; leave one mug out: AUC {loo['auc_model']:.2f} "
              f"(physics rule {loo['auc_physics']:.2f}); pick held {loo['pick_model']:.2f} (physics "
              f"{loo['pick_physics']:.2f}, random {loo['pick_random']:.2f}, any {loo['any_held']:.2f}) -> {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
