"""``cmt bench``: the paper's Tables 1-3 for every hand, cross-embodiment and real objects.

Heavy imports happen inside the handler; see :mod:`cmt_core.bench` for the harness.
"""

from __future__ import annotations

import shlex
from pathlib import Path

from ._common import add_parser, declare_outputs, print_json
from .checks import Checker, count, declare_checks, shard

EXAMPLE = (
    "OMP_NUM_THREADS=1 cmt bench --out bench/quick --profile quick          # ~15 min on 2 CPU cores\n"
    "  cmt bench --out bench/quick --profile quick --shard 0/2 & cmt bench --out bench/quick --profile quick --shard 1/2; wait\n"
    "  cmt bench --out bench/quick --profile quick --merge                  # report from all shards' records\n"
    "  cmt bench --out bench/full --profile full --hands shadowhand inspire mano --shard 3/16   # then --merge"
)

DESCRIPTION = """\
Benchmark the compared methods (analytical synthesis, a nearest-neighbour transfer baseline,
Ours-Contact, Ours, and the ablations of the paper's Table 3) on novel instances of seen
categories, on unseen categories and on real YCB scans, for each hand of --hands, plus
ShadowHand templates transferred to the other hands. Writes OUT/report.md (tables with 95 %
intervals, PNG plots, the command, versions, machine and seeds) and OUT/tables.json.

Every (method, hand, object, task) cell is written to OUT/records/ as soon as it finishes,
so rerunning the same command resumes; --shard K/N runs the K-th of N blocks (any machines,
any order) and each run merges all records present into the report (--merge only merges).
The ground-truth data is built into --data (default OUT/data, resumable) or read from an
existing `cmt data build` folder. Ablation checkpoints: --ablations DIR with one sub-folder
per ablation (no_aa, no_ae, cascade_independent, cascade_unified, no_text); the rows of
missing ones say "not trained" with the `cmt train` command that makes them.
Profiles: quick (~15 min on 2 cores), cpu (~1 h on 2 cores, 24 grasps per method and hand
on seen categories: the README's figures), default (a workstation),
full (GPU machines and clusters; shard it). Run with OMP_NUM_THREADS=1 on shared CPUs."""


def register(sub) -> None:
    p = add_parser(sub, "bench", "benchmark tables (paper Tables 1-3, per hand, cross-embodiment, real objects)", EXAMPLE,
                   description=DESCRIPTION)
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (records, data, report)")
    p.add_argument("--profile", default="quick", choices=["quick", "cpu", "default", "full"], help="benchmark size (default quick)")
    p.add_argument("--hands", nargs="+", metavar="HAND", help="hands of the per-embodiment tables (default: the profile's)")
    p.add_argument("--shard", type=shard, metavar="K/N", help="run only the K-th of N blocks of cells (K from 0)")
    p.add_argument("--data", metavar="DIR", help="ground-truth dataset folder (default OUT/data; built when absent)")
    p.add_argument("--checkpoint", metavar="DIR", help="transfer model (default: $CMT_CHECKPOINT or the shipped one)")
    p.add_argument("--ablations", metavar="DIR", help="folder with one checkpoint sub-folder per ablation")
    p.add_argument("--simulator", metavar="NAME", help="simulator (default: the best available, see `cmt simulators`)")
    p.add_argument("--reference", metavar="DIR",
                   help="root of the real reference data, YCB scans in DIR/objects/ycb (default: $CMT_REFERENCE_DIR; "
                        "none: no real-object tables)")
    p.add_argument("--ycb", metavar="DIR", help="the YCB scans' folder itself (overrides --reference; default: $CMT_YCB)")
    p.add_argument("--limit", type=count(1), metavar="N", help="run at most N cells, then merge (a smoke run)")
    p.add_argument("--merge", action="store_true", help="only build the report from the records present")
    p.add_argument("--threads", type=count(1), default=1, help="torch CPU threads (default 1; shard across processes instead)")
    p.add_argument("--json", action="store_true", help="print the summary (and every table's figures) as JSON")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)
    declare_checks(p, check)
    declare_outputs(p, lambda a: ([], [a.out]))


def check(args) -> None:
    c = Checker(args)
    c.hands(args.hands)
    c.simulator(args.simulator)
    c.checkpoint(args.checkpoint)
    for flag, path in (("--ablations", args.ablations), ("--reference", args.reference), ("--ycb", args.ycb)):
        c.exists(path, flag, "folder")


def options_from_args(args):
    from ..bench.runner import BenchOptions
    from ..bench.profiles import get_profile

    profile = get_profile(args.profile)
    out = Path(args.out)
    hands = tuple(args.hands) if args.hands else profile.hands
    command = _reconstruct(args)
    opts = BenchOptions(out=out, hands=hands, data=Path(args.data) if args.data else out / "data", checkpoint=args.checkpoint,
                        ablations=Path(args.ablations) if args.ablations else None, simulator=args.simulator,
                        ycb=Path(args.ycb) if args.ycb else None, command=command, progress=not args.no_progress,
                        reference=Path(args.reference) if args.reference else None)
    return profile, opts


def _reconstruct(args) -> str:
    parts = ["cmt", "bench", "--out", str(args.out), "--profile", args.profile]
    for flag, val in (("--hands", args.hands), ("--shard", args.shard), ("--data", args.data),
                      ("--checkpoint", args.checkpoint), ("--ablations", args.ablations), ("--simulator", args.simulator),
                      ("--reference", args.reference), ("--ycb", args.ycb), ("--limit", args.limit)):
        if val is None:
            continue
        parts += [flag, *(val if isinstance(val, (list, tuple)) else [str(val)])]
    return " ".join(shlex.quote(p) for p in parts)


def run(args) -> int:
    import torch

    from ..bench.runner import merge, parse_shard, run_bench
    from ..errors import CmtError

    torch.set_num_threads(max(1, args.threads))
    profile, opts = options_from_args(args)
    if args.merge:
        if args.shard or args.limit:
            raise CmtError("--merge builds the report only; drop --shard/--limit")
        rep = merge(opts.out, profile, opts)
        summary = {"report": str(rep["path"]), "complete": rep["complete"], "tables": rep["tables"]}
    else:
        if args.limit is not None and args.limit < 1:
            raise CmtError("--limit must be at least 1")
        summary = run_bench(profile, opts, shard=parse_shard(args.shard), limit=args.limit)
    if args.json:
        print_json(summary)
        return 0
    if "planned" in summary:
        print(f"cmt bench: {summary['ran']} cell(s) run this time, {summary['mine']} in this shard, {summary['planned']} planned; "
              f"{summary['wall_seconds'] / 60:.1f} min")
    print(f"report: {summary['report']}" + ("" if summary["complete"] else " (incomplete: some cells have no record yet)"))
    return 0
