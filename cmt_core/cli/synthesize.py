"""``cmt synthesize``: analytical grasps of any hand on a mesh, optionally for a task.

The grasps come from the DexGraspNet-style energy of :mod:`cmt_core.synthesis` and are kept
only when the simulator accepts them (the registry's default unless ``--simulator``).
A task needs part labels: a sidecar JSON next to the mesh (see
:mod:`cmt_core.data.user_meshes`; generated instances saved by ``cmt data build`` have one).
"""

from __future__ import annotations

import sys
from pathlib import Path

from ..errors import CmtError
from ._common import add_parser, declare_outputs, print_json
from .checks import MAX_NUM, MAX_NUM_WHY, Checker, count, declare_checks, positive

#: the example of --help (tests run it as written, from the repository root)
EXAMPLE = (
    "cmt synthesize --hand shadowhand --object cmt_core/assets/templates/template_mug.ply "
    "--task 'hold the mug by its handle' --num 2 --out out/mug_grasps.json\n"
    "  cmt synthesize --hand mano --object my_scan.stl --num 4 --out out/scan_grasps.json --simulator geometry"
    "   # task-free, on your own mesh"
)


def register(sub) -> None:
    p = add_parser(
        sub,
        "synthesize",
        "analytical grasps (force closure + penetration + task parts) validated in a simulator",
        EXAMPLE,
    )
    p.add_argument("--hand", required=True, help="registered hand (see `cmt hands`)")
    p.add_argument("--object", required=True, metavar="MESH", help="object mesh in metres (obj, stl, ply, ...)")
    what = p.add_mutually_exclusive_group()
    what.add_argument("--task", metavar="TEXT", help="task text or name of the object's category (needs part labels)")
    what.add_argument("--parts", nargs="+", metavar="PART", help="object parts the hand may touch (needs part labels)")
    p.add_argument("--category", help="object category (default: from the label sidecar, else the mesh's folder)")
    p.add_argument("--approach", help="side the hand comes from: +x, -x, +y, -y, +z, -z (default: the task's)")
    p.add_argument("--num", type=count(1, MAX_NUM, MAX_NUM_WHY), default=8, help="grasps to keep (default 8)")
    p.add_argument("--out", required=True, metavar="FILE", help="grasp file to write (JSON, docs/grasp_file.md)")
    p.add_argument("--seed", type=count(0), default=0)
    p.add_argument("--steps", type=count(1), help="optimisation steps per round (default 200)")
    p.add_argument("--restarts", type=count(1), help="grasps optimised per round (default 32)")
    p.add_argument("--rounds", type=count(1), help="rounds at most (default 3)")
    p.add_argument("--points", type=count(16), default=2048, help="object surface points (default 2048)")
    p.add_argument("--scale", type=positive, default=1.0, help="multiply the mesh coordinates (0.001 for millimetres)")
    p.add_argument("--simulator", help="simulator name, or 'none' to keep grasps on the geometric filters alone")
    p.add_argument("--trials", type=count(1), help="simulator trials per grasp (lift protocol default: 10)")
    p.add_argument("--protocol", default="lift", choices=["lift", "six_directions"])
    p.add_argument("--device", default="cpu")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--threads", type=count(1), default=1,
                   help="torch CPU threads (default 1: the batches are small, and on a shared 2-core machine "
                        "2 threads ran a tiny build 6x slower than 1; shard across processes instead)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)
    declare_checks(p, check)
    declare_outputs(p, lambda a: ([a.out], []))


def check(args) -> None:
    c = Checker(args)
    c.hand(args.hand)
    c.object_file(args.object, need_mesh=True, why="grasp synthesis needs a mesh")
    if (args.simulator or "").lower() != "none":
        if not c.registry.simulator_names():
            from ..synthesis.errors import SynthesisError

            raise SynthesisError(
                "no simulator is registered, so grasps cannot be validated; install one (pip install 'cmt[sim]', "
                "see `cmt simulators`) or pass --simulator none to keep grasps on the geometric filters alone"
            )
        c.simulator(args.simulator)
    if args.approach is not None:
        from ..synthesis.region import APPROACH_SIDES

        if args.approach not in APPROACH_SIDES:
            raise CmtError(f"--approach must be one of {', '.join(sorted(APPROACH_SIDES))}, got {args.approach!r}")
    c.device(args.device)
    c.num(args.num, "synthesize")


def run(args) -> int:
    from ..data.user_meshes import load_user_object
    from ..objects.cloud import ObjectCloud
    from ..plugins import build_registry
    from ..data.task_synthesis import resolve_task, synthesize_for_task
    from ..synthesis import SynthesisConfig
    from ..synthesis.errors import SynthesisError

    import torch

    torch.set_num_threads(max(1, args.threads))
    if args.num < 1:
        raise SynthesisError(f"--num must be at least 1, got {args.num}")
    registry = build_registry()
    if (args.simulator or "").lower() != "none" and not registry.simulator_names():
        raise SynthesisError(
            "no simulator is registered, so grasps cannot be validated; install one (pip install 'cmt[sim]', "
            "see `cmt simulators`) or pass --simulator none to keep grasps on the geometric filters alone"
        )
    hand = registry.load_hand(args.hand, device=args.device)  # UnknownHandError lists the registered ones
    user = load_user_object(args.object, category=args.category, scale=args.scale)
    mesh = user.load_mesh()  # units checked here (MeshError names the scale to pass)
    obj = ObjectCloud.from_mesh(mesh, args.points, seed=0, source=str(user.path))
    choice = resolve_task(user, args.task, parts=args.parts, approach=args.approach)
    cfg = SynthesisConfig(progress=not args.no_progress, protocol=args.protocol, trials=args.trials)
    changes = {k: v for k, v in (("steps", args.steps), ("restarts", args.restarts), ("max_rounds", args.rounds)) if v is not None}
    cfg = cfg.with_(**changes)
    simulator = None
    if (args.simulator or "").lower() != "none":
        simulator = registry.load_simulator(args.simulator)
    out = Path(args.out)
    gs = synthesize_for_task(hand, user, choice.task, parts=None if choice.task else choice.parts,
                             approach=choice.approach, num=args.num, config=cfg, simulator=simulator, cloud=obj,
                             seed=args.seed)
    gs.set_object(args.object, out)
    parts = gs.extra.get("task_parts")
    summary = dict(gs.extra["synthesis"])
    summary.update(hand=hand.name, object=str(user.path), task=None if choice.task is None else choice.task.key,
                   parts=parts)
    if not gs.grasps:
        msg = (f"no grasp passed (yield {summary['accepted']}/{summary['attempted']}; rejected {summary['rejected']}); "
               f"{args.out} not written. Try more --steps, --restarts or --rounds.")
        if args.json:
            print_json(dict(summary, error=msg))
        print(f"cmt synthesize: {msg}", file=sys.stderr)
        return 1
    from ..grasp_file import save_grasp_file

    save_grasp_file(gs, out)
    if args.json:
        print_json(dict(summary, out=str(out)))
    else:
        print(f"{hand.name}: kept {summary['kept']} grasps, yield {summary['accepted']}/{summary['attempted']} "
              f"= {summary['yield']:.2f} ({summary['simulator'] or 'no simulator'}); rejected {summary['rejected']} -> {out}")
    return 0
