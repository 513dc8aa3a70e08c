"""``cmt transfer``: template grasp + new object + task → grasps of any hand."""

from __future__ import annotations

from ..errors import CmtError
from ._common import add_parser, declare_outputs, print_json, print_table
from .checks import (MAX_NUM, MAX_NUM_WHY, MIN_POINTS, Checker, add_older_name, count, declare_checks, positive,
                     template_hint)

#: the example of --help (tests run it as written, from the repository root)
EXAMPLE = (
    "cmt transfer --template cmt_core/assets/templates/mug_hold_handle_shadowhand.json "
    "--object cmt_core/assets/templates/template_mug.ply --task 'hold the mug by its handle' "
    "--hand inspire --num 4 --out out/mug_inspire.json\n"
    "  cmt transfer --template cmt_core/assets/templates/mug_hold_handle_shadowhand.json "
    "--object cmt_core/assets/templates/template_mug.ply --task 'hold the mug by its handle' "
    "--hand inspire --num 4 --selection sim --check-simulator geometry --out out/mug_inspire_checked.json"
    "   # each grasp the best of 3 candidates by a short simulation\n"
    "  cmt transfer --template cmt_core/assets/templates/mug_hold_handle_mano.json --object scan.obj "
    "--scale 0.001 --align none --task 'hold the mug by its handle' --simulate --out out/scan.json   "
    "# your scan, in mm"
)


def register(sub) -> None:
    p = add_parser(
        sub,
        "transfer",
        "transfer template grasps (any hand) onto a new object for a task, as grasps of any hand",
        EXAMPLE,
        description=(
            "Maps of the template grasps on their object → the cascaded diffusion model samples the "
            "new object's contact, part and direction maps for the task → robust filter → grasp "
            "recovery for --hand (default: the template's hand) → optional simulation. Writes the "
            "grasp file (with per-grasp metrics) and the sampled maps (<out stem>.maps.npz)."
        ),
    )
    p.add_argument("--template", required=True, metavar="FILE", help="template grasp file (any registered hand)")
    p.add_argument("--template-object", metavar="MESH", help="template object (default: the mesh the grasp file names)")
    p.add_argument("--object", required=True, metavar="FILE", help="target object: mesh (.obj/.stl/.ply/.off/.glb/.gltf) or point cloud (.ply/.npy/.npz/.xyz), metres")
    p.add_argument("--task", required=True, help="task text, e.g. 'hold the mug by its handle'")
    p.add_argument("--hand", help="target hand (default: the template's; see `cmt hands`)")
    p.add_argument("--num", type=count(1, MAX_NUM, MAX_NUM_WHY), default=8, metavar="N", help="grasps to produce (default 8)")
    p.add_argument("--out", required=True, metavar="FILE", help="grasp file to write (.json); maps go to <stem>.maps.npz")
    p.add_argument("--scale", type=positive, default=1.0, help="scale of the target object (0.001 for millimetres)")
    p.add_argument("--align", default="auto", metavar="auto|none|FILE",
                   help="frame of the target: 'auto' aligns it to the template (up axis, yaw; default), 'none' "
                        "trusts it is in the template's frame, FILE holds a 4x4 rigid transform target → template")
    p.add_argument("--checkpoint", metavar="DIR", help="model checkpoint (default: $CMT_CHECKPOINT or the shipped model)")
    p.add_argument("--sampler", choices=["ddim", "ddpm"], default="ddim", help="diffusion sampler (default ddim)")
    p.add_argument("--sampler-steps", type=count(1), metavar="S", help="denoising steps (default: 50 for ddim, T for ddpm)")
    p.add_argument("--points", type=count(MIN_POINTS), metavar="N", help="object points (default: the model's)")
    add_recovery_steps(p)
    p.add_argument("--restarts", type=count(1), default=None,
                   help="recovery restarts per map sample (default 3; 2 with --energy paper)")
    add_pair_candidates(p)
    p.add_argument("--samples", type=count(1), default=None, metavar="S",
                   help="map samples per returned grasp (default 2; 1 with --energy paper): each grasp is the best "
                        "of S x restarts candidates")
    p.add_argument("--energy", choices=["physics", "paper"], default="physics",
                   help="recovery energy: 'physics' (default: adds object-in-hand penetration, self-penetration and "
                        "closure) or 'paper' (the paper's energy, one sample, restarts chosen by energy)")
    p.add_argument("--selection", choices=["learned", "physics", "energy", "sim"], default=None,
                   help="how candidates are ranked: 'learned' (penetration gate, then the hand's fitted selection "
                        "model; default, 'physics' for a hand without one; 'energy' with --energy paper), 'physics' "
                        "(the gate, then energy), 'energy', or 'sim' ('physics', then a short simulation of each "
                        "grasp's best candidates keeps the one held most; costs simulation time)")
    add_sim_check(p, "--simulator, else the best available")
    p.add_argument("--no-filter", action="store_true", help="skip the robust filter")
    p.add_argument("--simulate", action="store_true", help="evaluate the grasps in the default simulator")
    p.add_argument("--simulator", metavar="NAME", help="simulator for --simulate (default: best available)")
    p.add_argument("--protocol", default="lift", choices=["lift", "six_directions"])
    p.add_argument("--trials", type=count(1), metavar="N", help="simulation trials per grasp (lift default 10)")
    p.add_argument("--workers", type=count(1), default=1, metavar="N", help="simulation worker processes")
    p.add_argument("--pictures", action="store_true", help="also write PNG pictures and an HTML viewer")
    p.add_argument("--seed", type=count(0), default=0)
    p.add_argument("--device", default="cpu", help="cpu, cuda, cuda:N or auto (default cpu)")
    p.add_argument("--threads", type=count(1), default=None, help="torch CPU threads (default: torch's)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=run)
    declare_checks(p, check)
    declare_outputs(p, _outputs)


def add_pair_candidates(p) -> None:
    """``--pair-candidates N`` (:attr:`cmt_core.recovery.config.RecoveryConfig.pair_candidates`)."""
    p.add_argument("--pair-candidates", type=count(0), default=0, metavar="N",
                   help="watch the N closest (object point, hand primitive) pairs for the object inside the hand, "
                        "re-choosing the penalised ones at every step (default 0: fixed between searches; try 2048 "
                        "for thin-walled objects such as cups)")


def add_sim_check(p, default_simulator: str = "the best available") -> None:
    """``--check-candidates``, ``--check-trials`` and ``--check-simulator`` of ``--selection sim``
    (:class:`cmt_core.transfer.config.SimCheck`)."""
    p.add_argument("--check-candidates", type=count(1), default=None, metavar="N",
                   help="with --selection sim: best-scoring candidates simulated per grasp (default 3)")
    p.add_argument("--check-trials", type=count(1), default=None, metavar="N",
                   help="with --selection sim: trials per checked candidate (default 3)")
    p.add_argument("--check-simulator", metavar="NAME",
                   help=f"with --selection sim: simulator of the check (default: {default_simulator})")


def check_sim_check(c, args, kind: str, simulator: str | None = None) -> None:
    """Refuse ``--check-*`` without ``--selection sim``, and ``--selection sim`` on a point cloud
    (``kind`` of ``--object``) or with an unknown simulator."""
    checks_given = [f for f in ("check_candidates", "check_trials", "check_simulator") if getattr(args, f) is not None]
    if checks_given and args.selection != "sim":
        flags = ", ".join("--" + f.replace("_", "-") for f in checks_given)
        raise CmtError(f"{flags} set how --selection sim checks candidates; add --selection sim or drop them")
    if args.selection == "sim":
        c.simulator(args.check_simulator or simulator)
        if kind == "point cloud":
            raise CmtError(f"--selection sim simulates candidates on the object's mesh, and {args.object} is a "
                           "point cloud; pass a mesh or choose another --selection")


def sim_check_of(args, simulator: str | None = None):
    """The :class:`~cmt_core.transfer.config.SimCheck` the ``--check-*`` flags ask for."""
    from ..transfer.config import SimCheck

    return SimCheck(candidates=args.check_candidates or SimCheck.candidates, trials=args.check_trials or SimCheck.trials,
                    simulator=args.check_simulator or simulator)


def add_recovery_steps(p) -> None:
    """``--recovery-steps`` (and its older name ``--steps``, left out of --help)."""
    p.add_argument("--recovery-steps", type=count(1), default=200, metavar="S",
                   help="recovery optimisation steps (default 200)")
    add_older_name(p, "--steps", "--recovery-steps")


def check(args) -> None:
    c = Checker(args)
    if not args.task.strip():
        raise CmtError("--task is empty; describe the task, e.g. 'hold the mug by its handle'")
    grasps = c.grasp_file(args.template, "--template", hint=template_hint())
    c.hand(args.hand)
    if args.template_object is not None:
        c.object_file(args.template_object, "--template-object")
    else:
        grasps.require_object_path()  # names every path it tried
    kind = c.object_file(args.object)
    if args.simulate:
        if kind == "point cloud":
            raise CmtError(f"--simulate needs the target's mesh, and {args.object} is a point cloud; run without "
                           "--simulate or pass a mesh")
        c.simulator(args.simulator)
    elif args.simulator is not None:
        c.simulator(args.simulator)
    check_sim_check(c, args, kind, args.simulator)
    if args.align not in ("auto", "none"):
        c.exists(args.align, "--align")
    c.checkpoint(args.checkpoint)
    c.device(args.device)
    c.num(args.num, "transfer")


def _outputs(args):
    from pathlib import Path

    out = Path(args.out)
    maps = out.with_name(out.stem + ".maps.npz")  # TransferResult.maps_path
    pictures = out.with_name(out.stem + "_pictures") if args.pictures else None  # viz.transfer_pictures_dir
    return [out, maps], [pictures]


def run(args) -> int:
    from dataclasses import replace

    import torch

    from ..transfer import TransferConfig, TransferPipeline, TransferRequest

    if args.threads:
        torch.set_num_threads(args.threads)
    try:
        base = TransferConfig.paper() if args.energy == "paper" else TransferConfig()
        config = replace(
            base, sampler=args.sampler, sampler_steps=args.sampler_steps, num_points=args.points,
            use_filter=not args.no_filter, seed=args.seed,
            samples_per_grasp=args.samples or base.samples_per_grasp, selection=args.selection or base.selection,
            sim_check=sim_check_of(args, args.simulator),
        ).with_recovery(steps=args.recovery_steps, restarts=args.restarts or base.recovery.restarts, seed=args.seed,
                        pair_candidates=args.pair_candidates)
    except ValueError as exc:
        raise CmtError(str(exc)) from exc
    align = args.align
    if align not in ("auto", "none"):  # a transform file: read it before any work
        from ..objects.align import load_alignment_file

        align = load_alignment_file(align)
    pipe = TransferPipeline(checkpoint=args.checkpoint, device=args.device, config=config)
    result = pipe.run(TransferRequest(
        args.template, args.object, args.task, hand=args.hand, template_object=args.template_object,
        num=args.num, target_scale=args.scale, simulate=args.simulate, simulator=args.simulator,
        protocol=args.protocol, trials=args.trials, workers=args.workers, progress=not args.no_progress,
        align=align,
    ))
    grasp_path, maps_path = result.save(args.out)
    pictures = []
    if args.pictures:
        from ..viz import render_transfer_result, transfer_pictures_dir

        pictures = render_transfer_result(result, transfer_pictures_dir(grasp_path))
    summary = result.summary()
    summary["files"] = {"grasps": str(grasp_path), "maps": str(maps_path), "pictures": [str(p) for p in pictures]}
    if args.json:
        print_json(summary)
        return 0
    print_summary(summary)
    return 0


def print_summary(s: dict) -> None:
    from ..transfer import summary_row

    row = summary_row(s)
    cols = [c for c in row if "simulation" in s or c not in ("SR", "95% CI", "simulator")]
    print_table([row], cols)
    al = s.get("alignment")
    if al and al.get("method") == "auto":
        print(f"aligned the target to the template's frame (chamfer RMS {al['residual_m'] * 1000:.1f} mm; "
              "the transform is in the grasp file)")
    t = s["timings_s"]
    shown = {k: v for k, v in t.items() if k != "check" or v > 0}  # "check": only with --selection sim
    print("stages (s): " + ", ".join(f"{k} {v:.2f}" for k, v in shown.items()))
    files = s.get("files", {})
    print(f"wrote {files.get('grasps')} and {files.get('maps')}")
    if files.get("pictures"):
        print(f"pictures: {len(files['pictures'])} files in {str(files['pictures'][0]).rsplit('/', 1)[0]}")
