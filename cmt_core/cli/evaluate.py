"""``cmt evaluate``: simulate the grasps of a grasp file and report success, penetration, coverage."""

from __future__ import annotations

import json
import sys

from ._common import add_parser, declare_outputs, print_json, print_table


def register(sub) -> None:
    p = add_parser(
        sub,
        "evaluate",
        "simulate the grasps of a grasp file (success rate, penetration, coverage)",
        "cmt evaluate --grasps out/mug_shadowhand.json --protocol lift --workers 2 --out out/mug_eval.json",
        description=(
            "Evaluate every grasp of a grasp file (DESIGN.md §8) in a simulator. Protocols: 'lift' "
            "(squeeze, gravity, raise 10 cm, hold 60 steps; 10 randomly rotated trials per grasp; the "
            "paper's SR) and 'six_directions' (gravity along ±x, ±y, ±z, all six must hold). The default "
            "simulator is the available one of highest priority (see `cmt simulators`)."
        ),
    )
    p.add_argument("--grasps", required=True, metavar="FILE", help="grasp file (JSON, DESIGN.md §8)")
    p.add_argument("--simulator", metavar="NAME", help="registered simulator (default: best available)")
    p.add_argument("--protocol", default="lift", choices=["lift", "six_directions"], help="evaluation protocol (default: lift)")
    p.add_argument("--trials", type=int, metavar="N", help="trials per grasp for 'lift' (default 10)")
    p.add_argument("--seed", type=int, default=0, help="seed of the trial rotations (default 0)")
    p.add_argument("--workers", type=int, default=1, metavar="N", help="worker processes (spawn) over grasps")
    p.add_argument("--chunk", type=int, default=4, metavar="N", help="grasps per task (default 4)")
    p.add_argument("--out", metavar="FILE", help="write the results (JSON) here")
    p.add_argument("--json", action="store_true", help="print the results as JSON instead of a table")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)
    declare_outputs(p, lambda a: ([a.out], []))


def load_object_mesh(grasp_set):
    """The grasp file's object mesh, scaled, as a ``trimesh.Trimesh`` (metres)."""
    import trimesh

    from ..errors import GraspFileError, MeshError

    path = grasp_set.object_path()
    if path is None:
        raise GraspFileError(f"{grasp_set.path}: the grasp file names no object mesh ('object': {{'mesh': ...}})")
    if not path.is_file():
        raise MeshError(f"object mesh {path} (named by {grasp_set.path}) does not exist")
    try:
        mesh = trimesh.load(str(path), force="mesh")
    except Exception as exc:
        raise MeshError(f"cannot read object mesh {path}: {exc}") from exc
    if grasp_set.object_scale != 1.0:
        mesh.apply_scale(float(grasp_set.object_scale))
    return mesh


def run(args) -> int:
    from ..errors import CmtError
    from ..grasp_file import atomic_write_text, load_grasp_file
    from ..plugins import build_registry
    from ..sim.parallel import EvaluationJob, evaluate_parallel
    from ..sim.protocols import get_protocol
    from ..sim.result import summarize

    if args.workers < 1:
        raise CmtError("--workers must be at least 1")
    try:
        get_protocol(args.protocol, args.trials)
    except ValueError as exc:
        raise CmtError(str(exc)) from exc
    registry = build_registry()
    spec, note = registry.choose_simulator(args.simulator)
    if note:
        print(f"cmt evaluate: {note}", file=sys.stderr)
    grasp_set = load_grasp_file(args.grasps)
    hand = registry.load_hand(grasp_set.hand)
    poses = grasp_set.poses(hand)
    mesh = load_object_mesh(grasp_set)
    job = EvaluationJob(hand=hand.name, simulator=spec.name, protocol=args.protocol, seed=args.seed, trials=args.trials)

    bar = None
    if not args.no_progress:
        from tqdm import tqdm

        bar = tqdm(total=poses.shape[0], desc=f"{spec.name}/{args.protocol}", unit="grasp", file=sys.stderr)
    try:
        results = evaluate_parallel(
            registry,
            job,
            poses,
            mesh,
            workers=args.workers,
            chunk=max(1, args.chunk),
            progress=bar.update if bar is not None else None,
            hand=hand,
        )
    finally:
        if bar is not None:
            bar.close()

    summary = summarize(results)
    doc = {
        "grasp_file": str(args.grasps),
        "hand": hand.name,
        "object": str(grasp_set.object_path()),
        "object_scale": grasp_set.object_scale,
        "simulator": spec.name,
        "protocol": args.protocol,
        "seed": args.seed,
        "trials": args.trials,
        "summary": summary,
        "results": [r.to_dict() for r in results],
    }
    if args.out:
        atomic_write_text(args.out, json.dumps(doc, indent=1) + "\n")
    if args.json:
        print_json(doc)
        return 0
    print_table([_summary_row(spec.name, args.protocol, summary)], ["SR", "trial SR", "simulator", "protocol", "grasps", "pen mm (mean/max)", "coverage", "errors"])
    errors = [(i, r.error) for i, r in enumerate(results) if r.error]
    for i, err in errors[:5]:
        print(f"grasp #{i}: error: {err}")
    if len(errors) > 5:
        print(f"... and {len(errors) - 5} more errors (see --json)")
    if args.out:
        print(f"results written to {args.out}")
    return 0


def _fmt(x, spec: str) -> str:
    return "-" if x is None else format(x, spec)


def _summary_row(simulator: str, protocol: str, s: dict) -> dict:
    return {
        "SR": _fmt(s["success"], ".3f"),
        "trial SR": _fmt(s["mean_trial_rate"], ".3f"),
        "simulator": simulator,
        "protocol": protocol,
        "grasps": s["grasps"],
        "pen mm (mean/max)": f"{_fmt(s['penetration_mm_mean'], '.2f')}/{_fmt(s['penetration_mm_max'], '.2f')}",
        "coverage": _fmt(s["coverage_mean"], ".3f"),
        "errors": s["errors"],
    }
