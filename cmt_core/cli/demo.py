"""``cmt demo``: template mug → novel mug, "hold the mug by its handle", for any hand, offline."""

from __future__ import annotations

from ._common import add_parser, declare_outputs, print_json
from .checks import MAX_NUM, MAX_NUM_WHY, Checker, count, declare_checks
from .transfer import add_pair_candidates


def register(sub) -> None:
    p = add_parser(
        sub,
        "demo",
        "run the whole method offline: template mug grasp → novel mug, for a hand, simulated, with pictures",
        "cmt demo --hand inspire --out cmt_demo",
        description=(
            "A generated template mug with a synthesised template grasp, a novel generated mug and the "
            "task 'hold the mug by its handle': the shipped model samples the novel mug's maps, the "
            "robust filter and recovery give grasps for --hand, the default simulator lifts them, and "
            "pictures (PNG + an offline HTML viewer) are written under --out."
        ),
    )
    p.add_argument("--hand", default="shadowhand", help="hand to produce grasps for (default shadowhand; see `cmt hands`)")
    p.add_argument("--out", default="cmt_demo", metavar="DIR", help="output folder (default ./cmt_demo)")
    p.add_argument("--num", type=count(1, MAX_NUM, MAX_NUM_WHY), default=8, metavar="N", help="grasps (default 8)")
    p.add_argument("--no-simulate", action="store_true", help="skip the simulation")
    p.add_argument("--simulator", metavar="NAME", help="simulator (default: best available)")
    p.add_argument("--no-pictures", action="store_true", help="skip the pictures")
    p.add_argument("--selection", choices=["learned", "physics", "sim"], default=None,
                   help="how each grasp's candidates are chosen: 'learned' (the hand's fitted selection model; "
                        "default; 'physics' for a hand without one), 'physics' (the penetration gate, then "
                        "energy) or 'sim' (then a short simulation of the best three, in --simulator; see "
                        "`cmt transfer --help`)")
    add_pair_candidates(p)
    p.add_argument("--checkpoint", metavar="DIR", help="model checkpoint (default: the shipped one)")
    p.add_argument("--device", default="cpu")
    p.add_argument("--seed", type=count(0), default=0)
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=run)
    declare_checks(p, check)
    declare_outputs(p, lambda a: ([], [a.out]))


def check(args) -> None:
    c = Checker(args)
    c.hand(args.hand)
    if not args.no_simulate or args.selection == "sim":
        c.simulator(args.simulator)
    c.checkpoint(args.checkpoint)
    c.device(args.device)
    c.num(args.num, "demo")


def run(args) -> int:
    import time

    from ..transfer.demo import DEMO_TASK, run_demo
    from .transfer import print_summary

    t0 = time.perf_counter()
    config = None
    if args.selection is not None or args.pair_candidates:
        from ..transfer.config import SimCheck, TransferConfig

        config = TransferConfig(selection=args.selection or TransferConfig.selection,
                                sim_check=SimCheck(simulator=args.simulator))
        config = config.with_recovery(pair_candidates=args.pair_candidates)
    demo = run_demo(
        args.hand, args.out, num=args.num, simulate=not args.no_simulate, simulator=args.simulator,
        pictures=not args.no_pictures, checkpoint=args.checkpoint, device=args.device, seed=args.seed,
        progress=not args.no_progress, config=config,
    )
    summary = demo.result.summary()
    summary["files"] = demo.files
    summary["wall_s"] = round(time.perf_counter() - t0, 2)
    if args.json:
        print_json(summary)
        return 0
    print(f"cmt demo: {DEMO_TASK!r}, template {summary['template_hand']} grasp on the template mug "
          f"→ {summary['grasps']} {summary['hand']} grasps on a novel mug")
    print_summary(summary)
    print(f"template: {demo.files['template']}; objects in {demo.out}; total {summary['wall_s']:.1f} s")
    return 0
