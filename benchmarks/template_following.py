"""Do the transferred maps follow the template? Two templates, one target, one neutral text.

    OMP_NUM_THREADS=1 python benchmarks/template_following.py [--checkpoint DIR] [--json]

Two template grasps on the demo's template mug (generated mug instance 0), one holding the
handle and one wrapping the body (MANO grasps, ``cmt_core/assets/templates/mug_*_mano.json``), are
transferred to the demo's novel mug (instance 7, never trained on) with the same text,
"pick up the mug". For each template the sampled contact map (mean of ``--samples`` seeds)
is correlated (Pearson, over the novel mug's points) with each template's nearest-point copy
onto the novel mug (normalised frame). A model that follows the template correlates better
with its own template's copy than with the other's; the margin is printed per template.
"""

from __future__ import annotations

import argparse
import json
import sys

import torch

from cmt_core.data.categories import generate
from cmt_core.diffusion.prior import correspondence
from cmt_core.grasp_file import load_grasp_file
from cmt_core.objects.cloud import ObjectCloud
from cmt_core.transfer import TransferConfig, TransferPipeline
from cmt_core.transfer.assets import TEMPLATES_DIR
from cmt_core.transfer.demo import TARGET_SEED

TEMPLATES = {"handle": "mug_hold_handle_mano.json", "body": "mug_wrap_body_mano.json"}
TEXT = "pick up the mug"


def pearson(a: torch.Tensor, b: torch.Tensor) -> float:
    a, b = a - a.mean(), b - b.mean()
    return float((a * b).sum() / (a.norm() * b.norm()).clamp(min=1e-12))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--checkpoint", help="checkpoint (default: the shipped model)")
    ap.add_argument("--samples", type=int, default=4, help="sampled maps per template (default 4)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    pipe = TransferPipeline(checkpoint=args.checkpoint, config=TransferConfig())
    target = pipe.load_object(ObjectCloud.from_mesh(generate("mug", seed=TARGET_SEED).mesh, pipe.num_points, seed=0))
    sampled, copies = {}, {}
    for name, file in TEMPLATES.items():
        grasps = load_grasp_file(TEMPLATES_DIR / file)
        tcloud = pipe.load_object(grasps.object_path(), what="template")
        tmaps = pipe.template_maps(grasps, tcloud)
        indices = torch.zeros(args.samples, dtype=torch.long)  # the file's first grasp, several seeds
        gen = torch.Generator().manual_seed(0)
        maps = pipe.sample_maps(tcloud, tmaps, target, TEXT, indices, gen)
        sampled[name] = maps.contact.float().mean(0).cpu()
        idx, _, _ = correspondence(tcloud.points[None].float(), target.points[None].float(), k=1)
        copies[name] = tmaps.contact[0].float().cpu()[idx[0, :, 0]]
    rows = {}
    for name in TEMPLATES:
        other = next(n for n in TEMPLATES if n != name)
        own, cross = pearson(sampled[name], copies[name]), pearson(sampled[name], copies[other])
        rows[name] = {"corr_own_copy": own, "corr_other_copy": cross, "margin": own - cross}
    change = float((sampled["handle"] - sampled["body"]).abs().mean())
    copy_change = float((copies["handle"] - copies["body"]).abs().mean())
    out = {"checkpoint": str(pipe.checkpoint_path), "text": TEXT, "rows": rows,
           "mean_abs_change": change, "copy_mean_abs_change": copy_change}
    if args.json:
        json.dump(out, sys.stdout, indent=2)
        print()
        return 0
    print(f"checkpoint {out['checkpoint']}; text {TEXT!r}; {args.samples} samples per template")
    print(f"{'template':<10}{'corr(own copy)':>16}{'corr(other copy)':>18}{'margin':>9}")
    for name, r in rows.items():
        print(f"{name:<10}{r['corr_own_copy']:>16.3f}{r['corr_other_copy']:>18.3f}{r['margin']:>9.3f}")
    print(f"mean |contact(handle) - contact(body)| = {change:.3f} (the two copies differ by {copy_change:.3f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
