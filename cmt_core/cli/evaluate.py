"""``cmt evaluate``: simulate the grasps of a grasp file and report success, penetration, coverage."""

from __future__ import annotations

import json
import sys

from ..sim.object_mesh import changed_limits, load_object_mesh, simulator_options
from ..sim.physics import DEFAULT_PRESET, PRESET_NAMES
from ._common import add_parser, declare_outputs, print_json, print_table
from .checks import Checker, count, declare_checks, non_negative, positive

#: the example of --help (tests run it as written, from the repository root)
EXAMPLE = (
    "cmt evaluate --grasps cmt_core/assets/templates/mug_hold_handle_inspire.json --simulator geometry "
    "--out out/mug_eval.json\n"
    "  cmt evaluate --grasps out/mug_inspire.json --preset dexgraspbench --workers 2"
)

def register(sub) -> None:
    p = add_parser(
        sub,
        "evaluate",
        "simulate the grasps of a grasp file (success rate, penetration, coverage)",
        EXAMPLE,
        description=(
            "Evaluate every grasp of a grasp file (docs/grasp_file.md) in a simulator. Protocols: 'lift' "
            "(squeeze, gravity, raise 10 cm, hold 60 steps; 10 randomly rotated trials per grasp; the "
            "paper's SR) and 'six_directions' (gravity along ±x, ±y, ±z, all six must hold). The object's "
            "mass, friction and the test limits come from a preset (default 'cmt': the paper's lift with a "
            "0.1 kg object and friction 0.6; see docs/simulation.md), a --protocol-config TOML file, and "
            "--mass/--density/--friction. An object mesh that is a folder of convex hull meshes, or an OBJ "
            "of several convex bodies, is simulated with those pieces as they are. The default simulator "
            "is the available one of highest priority (see `cmt simulators`)."
        ),
    )
    p.add_argument("--grasps", required=True, metavar="FILE", help="grasp file (JSON, docs/grasp_file.md)")
    p.add_argument("--simulator", metavar="NAME", help="registered simulator (default: best available)")
    p.add_argument("--protocol", choices=["lift", "six_directions"], help="evaluation protocol (default: the preset's; lift for 'cmt')")
    p.add_argument("--preset", choices=list(PRESET_NAMES), help=f"named protocol and object physics (default {DEFAULT_PRESET}; docs/simulation.md)")
    p.add_argument("--protocol-config", metavar="FILE", help="TOML file: preset = ..., [object] mass/density/friction, [test] limits")
    p.add_argument("--mass", type=positive, metavar="KG", help="fixed object mass in kg (preset 'cmt': 0.1)")
    p.add_argument("--density", type=positive, metavar="KG_M3", help="object density in kg/m³; the mass then follows the volume")
    p.add_argument("--friction", type=non_negative, metavar="MU", help="hand-object friction coefficient (preset 'cmt': 0.6)")
    p.add_argument("--trials", type=count(1), metavar="N", help="trials per grasp for 'lift' (default 10)")
    p.add_argument("--seed", type=count(0), default=0, help="seed of the trial rotations (default 0)")
    p.add_argument("--workers", type=count(1), default=1, metavar="N", help="worker processes (spawn) over grasps")
    p.add_argument("--chunk", type=count(1), default=4, metavar="N", help="grasps per task (default 4)")
    p.add_argument("--out", metavar="FILE", help="write the results (JSON) here")
    p.add_argument("--json", action="store_true", help="print the results as JSON instead of a table")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)
    declare_checks(p, check)
    declare_outputs(p, lambda a: ([a.out], []))


def check(args) -> None:
    from ..errors import CmtError

    c = Checker(args)
    c.grasps_to_use(args.grasps)
    c.simulator(args.simulator)
    c.exists(args.protocol_config, "--protocol-config")
    try:
        resolve_preset(args)
    except ValueError as exc:
        raise CmtError(str(exc)) from exc


def run(args) -> int:
    from ..errors import CmtError
    from ..grasp_file import atomic_write_text, load_grasp_file
    from ..plugins import build_registry
    from ..sim.parallel import EvaluationJob, evaluate_parallel
    from ..sim.result import summarize

    if args.workers < 1:
        raise CmtError("--workers must be at least 1")
    try:
        preset = resolve_preset(args)
        protocol = preset.make_protocol()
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
    job = EvaluationJob(
        hand=hand.name, simulator=spec.name, protocol=protocol.name, seed=args.seed, trials=protocol.trials,
        simulator_options=simulator_options(spec, preset), protocol_options=changed_limits(protocol),
    )

    bar = None
    if not args.no_progress:
        from tqdm import tqdm

        bar = tqdm(total=poses.shape[0], desc=f"{spec.name}/{protocol.name}", unit="grasp", file=sys.stderr)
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
        "protocol": protocol.name,
        "seed": args.seed,
        "trials": protocol.trials,
        "parameters": preset.describe() | {"protocol": protocol.to_dict() | {"name": protocol.name, "trials": protocol.trials}},
        "summary": summary,
        "results": [r.to_dict() for r in results],
    }
    if args.out:
        atomic_write_text(args.out, json.dumps(doc, indent=1) + "\n")
    if args.json:
        print_json(doc)
        return 0
    print_table([_summary_row(spec.name, protocol.name, summary)], ["SR", "trial SR", "simulator", "protocol", "grasps", "pen mm (mean/max)", "coverage", "errors"])
    errors = [(i, r.error) for i, r in enumerate(results) if r.error]
    for i, err in errors[:5]:
        print(f"grasp #{i}: error: {err}")
    if len(errors) > 5:
        print(f"... and {len(errors) - 5} more errors (see --json)")
    if args.out:
        print(f"results written to {args.out}")
    return 0


def resolve_preset(args):
    """The :class:`~cmt_core.sim.physics.Preset` the options ask for: ``--protocol-config`` or
    ``--preset`` (default 'cmt'), then ``--protocol``, ``--trials``, ``--mass``, ``--density``
    and ``--friction`` on top."""
    from dataclasses import replace

    from ..sim.physics import get_preset, load_protocol_config

    if args.protocol_config and args.preset:
        raise ValueError("give --preset or --protocol-config (which may name a preset), not both")
    preset = load_protocol_config(args.protocol_config) if args.protocol_config else get_preset(args.preset or DEFAULT_PRESET)
    if args.protocol and args.protocol != preset.protocol:
        preset = replace(preset, protocol=args.protocol, limits={}, name=f"{preset.name}+{args.protocol}")
    if args.trials is not None:
        preset = replace(preset, trials=args.trials)
    if args.mass is not None and args.density is not None:
        raise ValueError("give --mass (kg) or --density (kg/m³), not both")
    obj = preset.object
    if args.mass is not None:
        obj = replace(obj, mass=args.mass)
    if args.density is not None:
        obj = replace(obj, mass=None, density=args.density)
    if args.friction is not None:
        obj = replace(obj, friction=args.friction)
    return replace(preset, object=obj)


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
