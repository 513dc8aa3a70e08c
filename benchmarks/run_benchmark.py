"""The paper's tables for cmt, and the exact command behind each (a thin wrapper of ``cmt bench``).

Every table comes from one ``cmt bench`` run (all tables share its records):

=====================================  ==============================================================
table                                  command
=====================================  ==============================================================
README figures (quick, ~15 min, 2 CPU) ``OMP_NUM_THREADS=1 cmt bench --out bench/quick --profile quick``
Table 1 (task-agnostic, seen, novel)   same run: section "Table 1 (<hand>)"
Table 2 (task-oriented, seen/unseen)   same run: sections "Table 2 (<hand>) ..."
Table 3 (ablations)                    same run with ``--ablations runs/ablations`` after training them:
                                       ``python benchmarks/run_benchmark.py train-ablations shipped_work``
per embodiment                         ``--hands shadowhand inspire mano`` (``default``/``full`` do all three)
cross-embodiment                       same run: ShadowHand templates → the profile's cross hands
real objects (YCB)                     same run: ``../shared/reference/objects/ycb`` (or ``--ycb DIR``)
clusters                               ``cmt bench --out B --profile full --shard K/N`` per job, then
                                       ``cmt bench --out B --profile full --merge``
=====================================  ==============================================================

Usage::

    python benchmarks/run_benchmark.py quick [cmt bench options]     # both cores: 2 shards + merge
    python benchmarks/run_benchmark.py seen-pairs WORK_DIR           # pair folders the shipped model trains on
    python benchmarks/run_benchmark.py train-ablations WORK_DIR [--out runs/ablations] [--dry-run]

``WORK_DIR`` is the folder of ``scripts/train_shipped_model.sh`` (default ``shipped_work``):
the ablations are trained on exactly the shipped model's pairs (16 seen categories of the
``transfer`` dataset and of the Inspire / MANO items) with ``configs/ablation_<name>.toml`` (the
shipped ``[train]`` table, one ``[model.ablation]`` switch).
"""

from __future__ import annotations

import argparse
import os
import shlex
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def seen_pairs(work: Path) -> list[str]:
    """Pair folders of the shipped model's training set under ``work``: the seen categories
    of ``transfer`` (ShadowHand) and of ``hands`` (Inspire and MANO)."""
    from cmt_core.data.categories import CATEGORIES

    dirs = [work / d / "pairs" / c for d in ("transfer", "hands") for c, s in CATEGORIES.items() if s.split == "seen"]
    dirs = [d for d in dirs if d.is_dir()]
    if not dirs:
        raise SystemExit(f"no pairs under {work}; build them with `bash scripts/train_shipped_model.sh {work}` (step 1)")
    return [str(d) for d in dirs]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="what", required=True)
    q = sub.add_parser("quick", help="the quick profile on two processes (two shards), then the merged report")
    q.add_argument("--out", default="bench/quick")
    q.add_argument("--shards", type=int, default=2)
    s = sub.add_parser("seen-pairs", help="print the shipped model's training pair folders")
    s.add_argument("work", nargs="?", default="shipped_work", type=Path)
    t = sub.add_parser("train-ablations", help="train every Table 3 checkpoint (one after another)")
    t.add_argument("work", nargs="?", default="shipped_work", type=Path)
    t.add_argument("--out", default="runs/ablations", type=Path)
    t.add_argument("--dry-run", action="store_true", help="print the commands only")
    args, rest = ap.parse_known_args(argv)

    if args.what == "seen-pairs":
        print(" ".join(shlex.quote(d) for d in seen_pairs(args.work)))
        return 0
    if args.what == "train-ablations":
        from cmt_core.bench.methods import ABLATIONS

        data = seen_pairs(args.work) if not args.dry_run else [f"$(python benchmarks/run_benchmark.py seen-pairs {args.work})"]
        for a in ABLATIONS:
            if not a.needs_training:
                continue
            cmd = ["cmt", "train", "--data", *data, "--out", str(args.out / a.name), "--config", a.config_file, "--resume",
                   "--no-progress"]
            print(" ".join(cmd), flush=True)
            if not args.dry_run:
                if not (args.out / a.name).exists():
                    cmd.remove("--resume")
                subprocess.run(cmd, check=True, cwd=ROOT)
        return 0
    env = dict(os.environ, OMP_NUM_THREADS=os.environ.get("OMP_NUM_THREADS", "1"))
    base = ["cmt", "bench", "--out", args.out, "--profile", "quick", "--no-progress", *rest]
    procs = [subprocess.Popen([*base, "--shard", f"{k}/{args.shards}"], env=env) for k in range(args.shards)]
    codes = [p.wait() for p in procs]
    if any(codes):
        return max(codes)
    return subprocess.run([*base, "--merge"], env=env).returncode


if __name__ == "__main__":
    sys.exit(main())
