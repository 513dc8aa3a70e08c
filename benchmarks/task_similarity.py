"""How close do new wordings of known tasks, and texts that are no task at all, come to the
task catalogue? The measurement behind ``cmt_core.transfer.task_match.MIN_SIMILARITY``.

With the shipped model's text encoder:

* **held-out paraphrases**: each catalogue text in turn is left out and matched against all
  the others (the texts of the other tasks and its own task's other wordings); the closest
  one should be a text of its own task, and its similarity is what a new wording of a known
  task scores;
* **new wordings** written here, of known tasks, matched against the whole catalogue;
* **not tasks**: actions no task describes and sentences about nothing graspable.

Prints each group's similarities (min, 5th percentile, median, max) and the wordings that
land nearest the threshold, and writes them as JSON with ``--out``::

    python benchmarks/task_similarity.py --out benchmarks/results/task_similarity.json
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch

#: new wordings of catalogue tasks (not in the catalogue), with the task each one means
NEW_WORDINGS = {
    "grab the mug by the handle": "mug/hold_handle",
    "pick up the cup by its handle": "mug/hold_handle",
    "hold the coffee mug using its handle": "mug/hold_handle",
    "wrap your fingers around the mug": "mug/wrap_body",
    "grip the body of the mug": "mug/wrap_body",
    "hold the bottle by the neck to carry it": "bottle/hold_neck",
    "twist open the bottle cap": "bottle/open_cap",
    "pour water from the bottle": "bottle/pour",
    "hold the hammer by the handle to hit a nail": "hammer/use",
    "look through the binoculars": "binoculars/look_through",
}
#: texts that describe no task of the catalogue
NOT_TASKS = [
    "juggle the mug on one finger",
    "balance the bottle on your nose",
    "throw the hammer across the room",
    "paint the mug blue",
    "put the mug in the dishwasher",
    "kick the ball",
    "the weather is nice today",
    "sing a song about the sea",
    "asdf qwerty zxcv",
    "what time is it",
    "spin the bottle on the table",
    "smash the binoculars with a rock",
    "lick the spoon",
    "fold the laundry",
    "drive the car to work",
    "hello",
]


def stats(values) -> dict:
    v = np.asarray(values, dtype=np.float64)
    return {"n": int(v.size), "min": round(float(v.min()), 3), "p05": round(float(np.percentile(v, 5)), 3),
            "median": round(float(np.median(v)), 3), "max": round(float(v.max()), 3)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--checkpoint", help="model checkpoint (default: the shipped one)")
    ap.add_argument("--out", help="write the figures as JSON here")
    args = ap.parse_args(argv)

    from cmt_core.data.tasks import all_tasks
    from cmt_core.diffusion.checkpoint import load_checkpoint
    from cmt_core.transfer.model_store import SHIPPED_CHECKPOINT
    from cmt_core.transfer.task_match import MIN_SIMILARITY, known_task_texts

    model = load_checkpoint(args.checkpoint or SHIPPED_CHECKPOINT).model
    encoder = model.text_encoder
    known = known_task_texts()
    owner = {}
    for t in all_tasks():
        for x in t.texts:
            owner[x] = t.key
    emb = torch.nn.functional.normalize(encoder.encode(known).float(), dim=-1)
    sims = emb @ emb.T

    held_out, own_task_first = [], 0
    for i, text in enumerate(known):
        if text not in owner:
            continue  # the task-free "grasp the X" texts
        row = sims[i].clone()
        row[i] = -2.0
        j = int(row.argmax())
        held_out.append(float(row[j]))
        own_task_first += owner.get(known[j]) == owner[text]

    def best(texts):
        e = torch.nn.functional.normalize(encoder.encode(texts).float(), dim=-1)
        s = e @ emb.T
        return [(t, known[int(s[k].argmax())], float(s[k].max())) for k, t in enumerate(texts)]

    new = best(list(NEW_WORDINGS))
    new_right = sum(owner.get(k) == NEW_WORDINGS[t] for t, k, _ in new)
    nots = best(NOT_TASKS)
    doc = {
        "encoder": type(encoder).__name__,
        "threshold": MIN_SIMILARITY,
        "held_out_paraphrases": stats(held_out) | {"closest_is_own_task": round(own_task_first / len(held_out), 3)},
        "new_wordings": stats([s for *_, s in new]) | {"closest_is_intended_task": f"{new_right}/{len(new)}"},
        "not_tasks": stats([s for *_, s in nots]),
        "new_wording_matches": [{"text": t, "closest": k, "similarity": round(s, 3)} for t, k, s in new],
        "not_task_matches": [{"text": t, "closest": k, "similarity": round(s, 3)} for t, k, s in nots],
        "held_out_below_threshold": round(float(np.mean(np.asarray(held_out) < MIN_SIMILARITY)), 3),
        "not_tasks_at_or_above_threshold": sum(s >= MIN_SIMILARITY for *_, s in nots),
    }
    for group in ("held_out_paraphrases", "new_wordings", "not_tasks"):
        print(f"{group:>22}: {doc[group]}")
    for t, k, s in sorted(nots, key=lambda r: -r[2])[:5]:
        print(f"  not a task {s:.3f}  {t!r} -> {k!r}")
    for t, k, s in sorted(new, key=lambda r: r[2])[:5]:
        print(f"  new wording {s:.3f}  {t!r} -> {k!r}")
    print(f"threshold {MIN_SIMILARITY}: {doc['held_out_below_threshold']:.1%} of held-out paraphrases below it, "
          f"{doc['not_tasks_at_or_above_threshold']} of {len(nots)} non-tasks at or above it")
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps(doc, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
