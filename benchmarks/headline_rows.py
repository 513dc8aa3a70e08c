"""The rows a user sees first, over several seeds: do transferred grasps hold?

    OMP_NUM_THREADS=1 python benchmarks/headline_rows.py --reference DIR [--seeds 0 1 2]
        [--hands shadowhand inspire mano] [--num 16] [--pair-candidates N] [--work headline_work]
        [--out benchmarks/results/headline_rows]

``--reference DIR`` is the folder holding ``objects/ycb`` (default ``$CMT_REFERENCE_DIR``).

Per hand and seed, three commands with their defaults, SAPIEN lift judging:

- ``cmt demo --hand H --num N --seed S`` (the generated novel mug);
- ``cmt transfer`` of the hand's own shipped handle template onto the YCB mug, ``--num N
  --simulate --seed S``;
- the same with the ShadowHand template (rows for the other hands).

Each run's ``--json`` summary is kept in ``--work`` as it finishes, so an interrupted run
resumes. The table pools the seeds: held grasps of N × seeds, the success rate with its
Wilson 95 % interval, and the seconds per returned grasp without simulation that the
command reports (wall time: run on an idle core to compare them).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

from cmt_core.intervals import wilson_interval

HANDS = ("shadowhand", "inspire", "mano")
NAMES = {"shadowhand": "ShadowHand", "inspire": "Inspire", "mano": "MANO"}
MUG = Path("objects") / "ycb" / "025_mug" / "nontextured.stl"
TASK = "hold the mug by its handle"


def rows_of(hands) -> list[tuple[str, str, str]]:
    """(row kind, template hand, hand) of every row: demo, own template, ShadowHand template."""
    out = [("demo", h, h) for h in hands] + [("ycb", h, h) for h in hands]
    return out + [("ycb", "shadowhand", h) for h in hands if h != "shadowhand"]


def command(kind: str, template_hand: str, hand: str, seed: int, num: int, reference: Path, work: Path,
            pair_candidates: int = 0) -> list[str]:
    """The ``cmt`` command line of one run (its grasps written under ``work``)."""
    from cmt_core.transfer.assets import template_grasp_file

    base = [sys.executable, "-m", "cmt_core.cli"]
    tail = ["--num", str(num), "--seed", str(seed), "--json", "--no-progress"]
    if pair_candidates:
        tail += ["--pair-candidates", str(pair_candidates)]
    if kind == "demo":
        return base + ["demo", "--hand", hand, "--out", str(work / f"demo_{hand}_s{seed}"), "--no-pictures", *tail]
    template = template_grasp_file(template_hand)
    if template is None:
        raise SystemExit(f"{template_hand} has no shipped handle template")
    return base + ["transfer", "--template", str(template), "--object", str(reference / MUG), "--task", TASK,
                   "--hand", hand, "--simulate", "--out", str(work / f"ycb_{template_hand}_{hand}_s{seed}.grasps.json"),
                   *tail]


def run_one(kind: str, template_hand: str, hand: str, seed: int, num: int, reference: Path, work: Path,
            pair_candidates: int = 0) -> dict:
    """The JSON summary of one run, from ``work`` when it finished before."""
    from cmt_core.io import atomic_write_text

    name = f"demo_{hand}_s{seed}.json" if kind == "demo" else f"ycb_{template_hand}_{hand}_s{seed}.json"
    dst = work / name
    if dst.is_file():
        return json.loads(dst.read_text())
    cmd = command(kind, template_hand, hand, seed, num, reference, work, pair_candidates)
    print(f"{name[:-5]}: running", file=sys.stderr, flush=True)
    proc = subprocess.run(cmd, capture_output=True, text=True, env={**os.environ, "OMP_NUM_THREADS": "1"})
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(cmd[2:])} failed:\n{proc.stderr[-2000:]}")
    atomic_write_text(dst, proc.stdout)
    return json.loads(proc.stdout)


def held_of(summary: dict) -> tuple[int, int]:
    """(held grasps, simulated grasps) of one summary."""
    sim = summary.get("simulation") or {}
    n = int(sim.get("grasps", 0))
    if not n:
        raise SystemExit(f"a run of {summary.get('hand')} holds no simulation; was --simulate given?")
    return round(float(sim["success"]) * n), n


def table(results: dict, seeds) -> str:
    """Markdown of the pooled rows."""
    lines = ["| run | hand | " + " | ".join(f"seed {s}" for s in seeds) + " | held | SR [95 % CI] | s / grasp |",
             "|---|---|" + "---|" * len(seeds) + "---|---|---|"]
    for (kind, template_hand, hand), per_seed in results.items():
        counts = [held_of(per_seed[s]) for s in seeds]
        held, n = sum(c[0] for c in counts), sum(c[1] for c in counts)
        lo, hi = wilson_interval(held, n)
        cpu = sum(per_seed[s]["seconds_per_grasp"] for s in seeds) / len(seeds)
        run = ("`cmt demo`" if kind == "demo" else
               "YCB mug, own template" if template_hand == hand else f"YCB mug, {NAMES.get(template_hand, template_hand)} template")
        lines.append(f"| {run} | {NAMES.get(hand, hand)} | " + " | ".join(f"{c[0]}/{c[1]}" for c in counts)
                     + f" | {held}/{n} | {held / n:.2f} [{lo:.2f}, {hi:.2f}] | {cpu:.2f} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter,
                                epilog="example:\n  OMP_NUM_THREADS=1 python benchmarks/headline_rows.py --reference ../ref "
                                       "--seeds 0 1 2")
    p.add_argument("--reference", type=Path, default=os.environ.get("CMT_REFERENCE_DIR") or None,
                   help="folder holding objects/ycb (default $CMT_REFERENCE_DIR)")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--hands", nargs="+", default=list(HANDS))
    p.add_argument("--num", type=int, default=16, help="grasps per run (default 16)")
    p.add_argument("--pair-candidates", type=int, default=0, metavar="N",
                   help="pass --pair-candidates N to every run (default 0: the commands' default)")
    p.add_argument("--work", type=Path, default=Path("headline_work"),
                   help="kept run summaries (resumable; one folder per setting)")
    p.add_argument("--out", type=Path, default=None, help="write OUT.md with the table")
    args = p.parse_args(argv)
    if args.reference is None or not (args.reference / MUG).is_file():
        raise SystemExit(f"--reference must name a folder with {MUG} (got {args.reference})")
    args.work.mkdir(parents=True, exist_ok=True)
    results = {}
    for row in rows_of(args.hands):
        results[row] = {s: run_one(*row, s, args.num, args.reference, args.work, args.pair_candidates)
                        for s in args.seeds}
    text = table(results, args.seeds)
    print(text)
    if args.out is not None:
        from cmt_core.io import atomic_write_text

        seeds = " ".join(map(str, args.seeds))
        extra = f" --pair-candidates {args.pair_candidates}" if args.pair_candidates else ""
        setting = f"`--pair-candidates {args.pair_candidates}`" if args.pair_candidates else "default settings"
        atomic_write_text(args.out.with_suffix(".md"),
                          f"SAPIEN lift, 10 trials, {args.num} grasps a run, {setting} "
                          f"(`OMP_NUM_THREADS=1 python benchmarks/headline_rows.py --reference DIR --seeds {seeds}{extra}`):"
                          f"\n\n{text}\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
