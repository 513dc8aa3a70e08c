"""``cmt eval-model``: does a transfer-model checkpoint transfer? Scores on held-out pairs."""

from __future__ import annotations

from ._common import add_parser, print_json
from .checks import Checker, add_older_name, count, declare_checks

COLUMNS = ("contact_rms", "contact_iou", "part_acc", "direction_cos")


def register(sub) -> None:
    p = add_parser(
        sub,
        "eval-model",
        "score a transfer-model checkpoint on held-out map pairs, next to no-learning baselines",
        "cmt eval-model --data data/pairs --split seen --sampler-steps 20   # a quicker look\n"
        "  cmt eval-model --checkpoint runs/cmt --data data/pairs --split unseen --json",
        description=(
            "Sample the target maps of held-out pairs (DDIM) and score them: contact RMS, contact IoU "
            "(points with contact >= 0.5), part accuracy and direction cosine on the true contact points. "
            "The nearest-template copy (in metres and in the normalised frame) and the all-zero map are "
            "scored beside the model, and the template sensitivity says how much the sampled contact "
            "changes when only the template changes (against how much the copies change). "
            "--split seen: held-out target instances (--held-out) of the 16 seen categories; "
            "--split unseen: pairs of the 8 unseen categories from their template instance."
        ),
    )
    p.add_argument("--checkpoint", help="checkpoint folder or training output (default: the shipped model)")
    p.add_argument("--data", required=True, nargs="+", metavar="DIR", help="folders of .npz map pairs (cmt data build's DIR/pairs)")
    p.add_argument("--split", choices=["seen", "unseen"], default="seen")
    p.add_argument("--held-out", metavar="REGEX",
                   help="object ids held out of training (default: the checkpoint's train.val_objects, else '_000[78]$')")
    p.add_argument("--max-pairs", type=count(1), default=96, help="score at most this many pairs, spread evenly (default 96)")
    p.add_argument("--sampler-steps", type=count(1), default=50, metavar="S",
                   help="denoising steps of the DDIM sampler (default 50)")
    add_older_name(p, "--steps", "--sampler-steps")
    p.add_argument("--seed", type=count(0), default=0)
    p.add_argument("--device", default="cpu")
    p.add_argument("--json", action="store_true", help="print the scores as JSON")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=run)
    declare_checks(p, check)


def check(args) -> None:
    c = Checker(args)
    c.checkpoint(args.checkpoint)
    for d in args.data:
        c.exists(d, "--data", "folder")
    c.device(args.device)


def run(args) -> int:
    from ..diffusion.checkpoint import load_checkpoint
    from ..diffusion.data import MapPairDataset
    from ..diffusion.evaluation import DEFAULT_HELD_OUT, evaluate, select_pairs
    from ..errors import CmtError
    from ..transfer import SHIPPED_CHECKPOINT

    ck = load_checkpoint(args.checkpoint or SHIPPED_CHECKPOINT, map_location=args.device)
    model = ck.model.eval()
    held_out = args.held_out or ck.train_config.get("val_objects") or DEFAULT_HELD_OUT
    data = MapPairDataset(args.data, num_points=model.config.num_points, seed=args.seed, train=False)
    indices = select_pairs(data, args.split, held_out, args.max_pairs)
    if not indices:
        raise CmtError(
            f"no {args.split} pairs under {' '.join(args.data)} (held out: {held_out!r}); build the pairs of "
            "every category with `cmt data build --profile transfer`"
        )
    result = evaluate(model, data, indices, split=args.split, steps=args.sampler_steps, seed=args.seed, progress=not args.no_progress)
    if args.json:
        print_json({"checkpoint": str(ck.path), "step": ck.step, "held_out": held_out,
                    "sampler_steps": args.sampler_steps, **result.to_dict()})
        return 0
    print(f"{result.pairs} {args.split} pairs, checkpoint {ck.path} (step {ck.step}), DDIM-{args.sampler_steps}")
    width = max(len(n) for n in result.rows) + 2
    print(" " * width + "".join(f"{c:>15}" for c in COLUMNS))
    for name, row in result.rows.items():
        print(f"{name:<{width}}" + "".join(f"{row[c]:>15.3f}" for c in COLUMNS))
    s = result.sensitivity
    if s:
        print(f"template sensitivity ({s['pairs']} swaps): mean |contact change| {s['model_change']:.3f} "
              f"(nearest copies change {s['copy_change']:.3f}, ratio {s['ratio']:.2f})")
    return 0
