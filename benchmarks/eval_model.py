"""Validation figures of a transfer-model checkpoint on held-out target objects.

    OMP_NUM_THREADS=1 python benchmarks/eval_model.py CHECKPOINT PAIR_DIR [PAIR_DIR ...]
        [--steps 50] [--val-fraction 0.1] [--seed 0]

The held-out pairs are those ``cmt train`` validates on (same ``split_by_object`` with the
same fraction and seed). For each pair the model samples the target's maps from the
template's (DDIM, ``--steps``) and the script prints, next to two baselines that need no
learning (an all-zero contact map, and the template's maps copied from the nearest
template point: the objects of a category share their canonical frame):

* contact RMS: per-pair RMS over points of predicted − true contact (what training logs);
* contact IoU: intersection over union of the points with contact ≥ 0.5 (what the robust
  filter and recovery use);
* part accuracy and direction cosine on the true contact points.
"""

from __future__ import annotations

import argparse

import torch
from scipy.spatial import cKDTree

from cmt_core.diffusion.checkpoint import load_checkpoint
from cmt_core.diffusion.data import MapPairDataset, collate_map_pairs, find_map_pair_files, split_by_object


def scores(contact, part, direction, truth) -> dict[str, float]:
    t = truth["target_contact"] > 0.5
    p = contact > 0.5
    rms = (contact - truth["target_contact"]).square().mean(-1).sqrt().mean()
    iou = ((p & t).sum(-1) / (p | t).sum(-1).clamp(min=1)).float().mean()
    acc = ((part == truth["target_part"]) & t).sum() / t.sum().clamp(min=1)
    cos = ((direction * truth["target_direction"]).sum(-1) * t).sum() / t.sum().clamp(min=1)
    return {"contact RMS": float(rms), "contact IoU": float(iou), "part acc": float(acc), "direction cos": float(cos)}


def nearest_template(batch) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    c, p, d = [], [], []
    for i in range(batch["target_points"].shape[0]):
        idx = torch.from_numpy(cKDTree(batch["template_points"][i].numpy()).query(batch["target_points"][i].numpy())[1])
        c.append(batch["template_contact"][i][idx])
        p.append(batch["template_part"][i][idx])
        d.append(batch["template_direction"][i][idx])
    return torch.stack(c), torch.stack(p), torch.stack(d)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("checkpoint")
    ap.add_argument("pairs", nargs="+")
    ap.add_argument("--steps", type=int, default=50)
    ap.add_argument("--val-fraction", type=float, default=0.1)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--training-pairs", type=int, default=0, metavar="K",
                    help="score K training pairs instead (does the model fit what it saw?)")
    args = ap.parse_args()
    ck = load_checkpoint(args.checkpoint)
    model = ck.model.eval()
    ds = MapPairDataset(find_map_pair_files(args.pairs), num_points=model.config.num_points, seed=args.seed, train=False)
    train, val = split_by_object(ds, args.val_fraction, args.seed)
    if args.training_pairs:
        val = train[: args.training_pairs]
    batch = collate_map_pairs([ds[i] for i in val])
    g = torch.Generator().manual_seed(args.seed)
    out = model.sample(batch["template_points"], batch["template_contact"], batch["template_part"],
                       batch["template_direction"], batch["target_points"], texts=batch["task_text"],
                       sampler="ddim", steps=args.steps, generator=g)
    rows = {
        f"model (step {ck.step}, DDIM-{args.steps})": scores(out["contact"], out["part"], out["direction"], batch),
        "all-zero contact": scores(torch.zeros_like(batch["target_contact"]), batch["target_part"] * 0,
                                   torch.zeros_like(batch["target_direction"]), batch),
        "nearest template point": scores(*nearest_template(batch), batch),
    }
    what = "training" if args.training_pairs else "held-out"
    print(f"{len(val)} {what} pairs ({len(train)} training pairs), N = {model.config.num_points}")
    cols = list(next(iter(rows.values())))
    print(f"{'':<34}" + "".join(f"{c:>15}" for c in cols))
    for name, r in rows.items():
        print(f"{name:<34}" + "".join(f"{r[c]:>15.3f}" for c in cols))
    print(f"mean predicted contact {float(out['contact'].mean()):.3f} (true {float(batch['target_contact'].mean()):.3f})")


if __name__ == "__main__":
    main()
