"""What the example scripts share: their options, the template, the target object, the table.

Each example is a short script built on :class:`cmt_core.transfer.TransferPipeline`; this
module keeps the plumbing (argument parsing, where the template grasp and the objects come
from, printing) out of them, so that each script shows only the transfer itself.
"""

from __future__ import annotations

from dataclasses import replace

import argparse
from pathlib import Path

from cmt_core.cli.checks import add_older_name
from cmt_core.transfer import TransferConfig, TransferPipeline
from cmt_core.transfer import summary_row as transfer_summary_row
from cmt_core.transfer.assets import template_grasp_file
from cmt_core.transfer.demo import DEMO_TASK, FALLBACK_TEMPLATE_HAND, TARGET_SEED, demo_objects

#: the template object every shipped template grasp was made on (``cmt demo`` writes it too)
TEMPLATE_CATEGORY = "mug"


def parser(doc: str, *, target: bool = True) -> argparse.ArgumentParser:
    """The options every example takes; ``doc`` (the script's docstring) becomes ``--help``.

    ``target``: also the options choosing the target object (a generated instance of
    ``--category``, or ``--object MESH``) and ``--task``.
    """
    p = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=Path, default=Path("examples_out"), metavar="DIR",
                   help="folder for the objects, grasp files and maps (default examples_out)")
    p.add_argument("--num", type=int, default=8, metavar="N", help="grasps per hand (default 8)")
    p.add_argument("--checkpoint", metavar="DIR", help="model checkpoint (default: $CMT_CHECKPOINT or the shipped model)")
    p.add_argument("--device", default="cpu", help="cpu, cuda, cuda:N or auto (default cpu)")
    p.add_argument("--points", type=int, metavar="N", help="object points N (default: the model's)")
    p.add_argument("--recovery-steps", type=int, default=200, metavar="S", help="grasp recovery steps (default 200)")
    add_older_name(p, "--steps", "--recovery-steps")
    p.add_argument("--restarts", type=int, default=None,
                   help="grasp recovery restarts per map sample (default: the pipeline's, 3)")
    p.add_argument("--energy", choices=["physics", "paper"], default="physics",
                   help="recovery energy (default physics; 'paper': the paper's recovery)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--no-simulate", dest="simulate", action="store_false", help="skip the simulated lift test")
    p.add_argument("--simulator", metavar="NAME", help="simulator (default: the best available; see `cmt simulators`)")
    p.add_argument("--template", type=Path, metavar="FILE",
                   help="template grasp file of any hand (default: the shipped mug template)")
    p.add_argument("--template-object", type=Path, metavar="MESH",
                   help="object of --template (default: the mesh its grasp file names)")
    if target:
        p.add_argument("--category", default="mug", help="category of the generated target object (default mug)")
        p.add_argument("--instance", type=int, default=TARGET_SEED,
                       help=f"seed of the generated target (default {TARGET_SEED}: a mug unseen in training)")
        p.add_argument("--object", type=Path, metavar="FILE",
                       help="target mesh or point cloud instead of a generated one (metres)")
        p.add_argument("--task", help=f"task text (default: {DEMO_TASK!r} for mugs, else the category's first task)")
    return p


def pipeline(args) -> TransferPipeline:
    """The transfer pipeline the options ask for (model loaded on first use)."""
    base = TransferConfig.paper() if args.energy == "paper" else TransferConfig()
    config = replace(base, num_points=args.points, seed=args.seed)
    config = config.with_recovery(steps=args.recovery_steps, restarts=args.restarts or base.recovery.restarts, seed=args.seed)
    return TransferPipeline(checkpoint=args.checkpoint, device=args.device, config=config)


def template(hand: str, args) -> tuple[Path, Path | None]:
    """(template grasp file, its object) for driving ``hand``.

    ``--template`` when given; else the shipped template of ``hand`` on the template mug,
    else ShadowHand's (the maps are hand-agnostic: a cross-embodiment transfer).
    """
    if args.template is not None:
        return args.template, args.template_object
    path = template_grasp_file(hand)
    if path is None and hand != FALLBACK_TEMPLATE_HAND:
        path = template_grasp_file(FALLBACK_TEMPLATE_HAND)
        if path is not None:
            print(f"no shipped {hand} template: using the {FALLBACK_TEMPLATE_HAND} one (cross-embodiment)")
    if path is None:
        raise SystemExit(
            "no shipped template grasp file (an incomplete install?); regenerate them with "
            "`python -m cmt_core.transfer.assets --build`, or pass --template FILE"
        )
    template_mesh, _ = demo_objects(args.out / "objects")
    return path, template_mesh


def target(args) -> Path:
    """The target object: ``--object``, else instance ``--instance`` of ``--category``."""
    if args.object is not None:
        return args.object
    from cmt_core.data.categories import generate

    path = args.out / "objects" / f"{args.category}_{args.instance:04d}.ply"
    if not path.is_file():
        path.parent.mkdir(parents=True, exist_ok=True)
        generate(args.category, seed=args.instance).save(path)
    return path


def task(args) -> str:
    """``--task``, else the canonical text of the category's first task."""
    if args.task:
        return args.task
    if args.category == TEMPLATE_CATEGORY:
        return DEMO_TASK
    from cmt_core.data.tasks import tasks_for

    return tasks_for(args.category)[0].text


def summary_row(result, label: str | None = None) -> dict:
    """One table row of a :class:`~cmt_core.transfer.TransferResult`, optionally labelled."""
    row = transfer_summary_row(result.summary())
    simulator = row.pop("simulator")
    if simulator != "-":  # one column: "SR (simulator)"
        row["SR"] = f"{row['SR']} ({simulator})"
    return {"object": label, **row} if label is not None else row


def print_table(rows: list[dict]) -> None:
    """Rows (dicts with the same keys) as a fixed-width table."""
    cols = list(rows[0])
    width = {c: max(len(c), *(len(str(r[c])) for r in rows)) for c in cols}
    print("  ".join(c.ljust(width[c]) for c in cols))
    print("  ".join("-" * width[c] for c in cols))
    for r in rows:
        print("  ".join(str(r[c]).ljust(width[c]) for c in cols))


def transfer_and_report(pipe: TransferPipeline, args, hand: str, template_hand: str | None = None):
    """The template of ``template_hand`` (default ``hand``) → grasps of ``hand`` on the
    target the options name; prints the summary row, saves, and returns the result."""
    grasps, grasps_object = template(template_hand or hand, args)
    obj = target(args)
    result = pipe.run(
        grasps, obj, task(args), hand=hand, template_object=grasps_object,
        num=args.num, simulate=args.simulate, simulator=args.simulator,
    )
    print_table([summary_row(result)])
    save(result, args.out / f"{obj.stem}_{hand}.json")
    return result


def save(result, path: Path) -> None:
    """Write the grasp file and its maps, and say where."""
    grasps, maps = result.save(path)
    print(f"wrote {grasps} and {maps}")
