"""``cmt train``: train the cascaded conditional diffusion model on map pairs.

The same entry point runs alone or under ``torchrun`` (DistributedDataParallel: gloo on
CPU, nccl with ``--device cuda``), on one machine or many::

    cmt train --data pairs/ --out runs/a
    torchrun --nproc_per_node 4 -m cmt_core.cli.train --data pairs/ --out runs/a --device cuda

Heavy imports (torch, the model) happen inside the handler, not at parser build time.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

from ._common import check_declared_outputs, declare_outputs
from .checks import Checker, count, declare_checks, positive, run_checks

EXAMPLE = (
    "cmt train --data data/pairs --out runs/cmt --max-steps 2000\n"
    "  cmt train --data data/pairs --out runs/cmt --resume            # continue after an interruption\n"
    "  cmt train --data data/pairs --out runs/paper --config configs/paper.toml\n"
    "  torchrun --nproc_per_node 2 -m cmt_core.cli.train --data data/pairs --out runs/ddp"
)

DESCRIPTION = """\
Train the cascaded conditional diffusion model (contact -> part -> direction) on template /
target map pairs: a directory of .npz files (as `cmt data build` writes) or a list of them.
Adam with the paper's lr 2e-4; a progress bar shows each loss term; the contact error of
sampled maps on held-out target objects is checked every --val-every steps; checkpoints
(safetensors weights + config JSON + optimizer state, written atomically) go to
OUT/checkpoints/, and --resume continues from the newest one.

--config takes a JSON or TOML file with a [model] table (see cmt_core.diffusion.config;
the default is the CPU-sized model; `preset = "paper"` starts from the paper's sizes and
the other keys override it) and a [train] table (see cmt_core.diffusion.training.TrainConfig).
Command-line options override the file. On a shared or oversubscribed CPU, run with
OMP_NUM_THREADS=1: torch's intra-op thread pool stalls when its threads lose their cores."""


def register(subparsers) -> argparse.ArgumentParser:
    """Add the ``train`` sub-command to an argparse ``subparsers`` object."""
    p = subparsers.add_parser(
        "train",
        help="train the cascaded diffusion model on map pairs",
        description=DESCRIPTION,
        epilog=f"example:\n  {EXAMPLE}",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_arguments(p)
    p.set_defaults(func=run)
    return p


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--data", required=True, nargs="+", metavar="DIR", help="directory of .npz map pairs (or .npz files)")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory (checkpoints, metrics)")
    p.add_argument("--config", metavar="FILE", help="JSON or TOML file with [model] and [train] tables")
    p.add_argument("--max-steps", type=count(1), metavar="N", help="stop after N optimizer steps in total")
    p.add_argument("--resume", action="store_true", help="continue from the newest checkpoint in --out")
    p.add_argument("--val-data", nargs="+", metavar="DIR", help="validation pairs (default: hold out target objects of --data)")
    p.add_argument("--device", default="cpu", help="cpu (default) or cuda; under torchrun each rank takes cuda:LOCAL_RANK")
    p.add_argument("--batch-size", type=count(1), metavar="B", help="batch size per process")
    p.add_argument("--lr", type=positive, help="learning rate (paper: 2e-4)")
    p.add_argument("--seed", type=count(0), help="seed of data order, noise and weights")
    p.add_argument("--val-every", type=count(1), metavar="N", help="validate every N steps")
    p.add_argument("--checkpoint-every", type=count(1), metavar="N", help="write a checkpoint every N steps")
    p.add_argument("--num-workers", type=count(0), metavar="W", help="DataLoader worker processes")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print a JSON summary at the end")
    declare_checks(p, check)
    declare_outputs(p, lambda a: ([], [a.out]))


def check(args) -> None:
    c = Checker(args, "train")
    for d in args.data:
        c.exists(d, "--data")
    for d in args.val_data or ():
        c.exists(d, "--val-data")
    c.exists(args.config, "--config")


_OVERRIDES = {
    "max_steps": "max_steps",
    "batch_size": "batch_size",
    "lr": "lr",
    "seed": "seed",
    "val_every": "val_every",
    "checkpoint_every": "checkpoint_every",
    "num_workers": "num_workers",
}


def _one(paths):
    return paths[0] if paths and len(paths) == 1 else paths


def run(args) -> int:
    """Handler of ``cmt train``; returns the exit code (0, or 130 when interrupted)."""
    import dataclasses

    from ..diffusion.checkpoint import read_checkpoint_config, upgrade_model_dict
    from ..diffusion.config import ModelConfig
    from ..diffusion.training import TrainConfig, cleanup_distributed, load_run_config, train
    from ..errors import CmtError

    if args.config:
        try:
            model_cfg, train_cfg = load_run_config(args.config)
        except (ValueError, OSError) as exc:
            raise CmtError(f"--config {args.config}: {exc}") from exc
    elif args.resume:
        meta = read_checkpoint_config(args.out)  # raises CheckpointError with what to do
        model_cfg = ModelConfig.from_dict(upgrade_model_dict(meta["model"]))
        train_cfg = TrainConfig.from_dict(meta.get("train") or {})
    else:
        model_cfg, train_cfg = ModelConfig(), TrainConfig()
    overrides = {field: getattr(args, arg) for arg, field in _OVERRIDES.items() if getattr(args, arg) is not None}
    try:
        train_cfg = dataclasses.replace(train_cfg, **overrides)
    except ValueError as exc:
        raise CmtError(str(exc)) from exc
    try:
        result = train(
            _one(args.data),
            args.out,
            model_config=model_cfg,
            train_config=train_cfg,
            resume=args.resume,
            val_data=_one(args.val_data) if args.val_data else None,
            device=args.device,
            progress=not args.no_progress,
            log=lambda msg: print(msg, file=sys.stderr),
        )
    finally:
        cleanup_distributed()
    if args.json and int(os.environ.get("RANK", "0")) == 0:
        print(
            json.dumps(
                {
                    "step": result.step,
                    "checkpoint": str(result.checkpoint) if result.checkpoint else None,
                    "validation": result.validation,
                    "interrupted": result.interrupted,
                },
                indent=2,
            )
        )
    return 130 if result.interrupted else 0


def main(argv: list[str] | None = None) -> int:
    """Standalone entry point (``python -m cmt_core.cli.train`` / ``torchrun -m ...``)."""
    from ..errors import CmtError

    parser = argparse.ArgumentParser(
        prog="cmt train", description=DESCRIPTION, epilog=f"example:\n  {EXAMPLE}",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_arguments(parser)
    args = parser.parse_args(argv)
    try:
        check_declared_outputs(args)
        run_checks(args)
        return run(args)
    except CmtError as exc:
        print(f"cmt train: error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
