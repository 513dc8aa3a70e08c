"""Benchmark analytical grasp synthesis and estimate the ``default`` dataset profile.

Prints, per hand: optimisation cost (s per step per restart), attempted and accepted grasps
per second, and the simulator-validated yield per category (first task of each category,
parts from the generated instance's face labels). Then it builds real ``default``-profile
work items (one per sampled category, first hand) in a temporary folder, times them, and
extrapolates the full ``default`` build (24 categories × 2 tasks × hands) and its size.

    python benchmarks/bench_synthesis.py                       # registry default simulator
    python benchmarks/bench_synthesis.py --plugin cmt_plugins.simulators.geometry --simulator geometry
    python benchmarks/bench_synthesis.py --hands mano shadowhand --categories mug hammer --restarts 12

Timings depend on the machine and its load: run it on the machine you will build on.
``--threads`` (default 1) sets torch's CPU threads.
"""

from __future__ import annotations

import argparse
import importlib
import json
import shutil
import sys
import tempfile
import time
from pathlib import Path

import torch

DEFAULT_CATEGORIES = ("cylinder_bottle", "mug", "hammer", "knife", "bowl", "power_drill")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--hands", nargs="+", help="hands (default: every registered hand)")
    ap.add_argument("--categories", nargs="+", default=list(DEFAULT_CATEGORIES))
    ap.add_argument("--restarts", type=int, default=12)
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--trials", type=int, default=5)
    ap.add_argument("--simulator", help="simulator name (default: the registry's default), or 'none'")
    ap.add_argument("--plugin", action="append", default=[], help="extra plugin module to register (repeatable)")
    ap.add_argument("--estimate-categories", nargs="+", default=["cylinder_bottle", "mug"],
                    help="categories whose default-profile work item is built and timed")
    ap.add_argument("--no-estimate", action="store_true", help="skip the default-profile estimate")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)

    torch.set_num_threads(args.threads)
    from cmt_core import build_registry
    from cmt_core.data.categories import generate
    from cmt_core.data.tasks import tasks_for
    from cmt_core.objects.cloud import ObjectCloud
    from cmt_core.synthesis import GraspSynthesis, SynthesisConfig, TaskRegion

    registry = build_registry(plugins=[importlib.import_module(m) for m in args.plugin])
    hands = args.hands or registry.hand_names()
    sim_name = args.simulator
    sim = None
    if (sim_name or "").lower() != "none":
        if not registry.simulator_names():
            print("no simulator registered: yields are on the geometric filters only (pass --plugin/--simulator)")
        else:
            sim = registry.load_simulator(sim_name)
    sim_label = getattr(sim, "name", "none")
    print(f"machine: torch {torch.__version__}, {args.threads} thread(s); simulator: {sim_label}; "
          f"restarts {args.restarts}, steps {args.steps}, sim trials {args.trials}")

    report = {"simulator": sim_label, "hands": {}, "estimate": None}
    for hname in hands:
        hand = registry.load_hand(hname)
        rows = []
        for cat in args.categories:
            lm = generate(cat, 0)
            task = tasks_for(cat)[0]
            obj = ObjectCloud.from_mesh(lm.mesh, 2048, seed=0)
            region = TaskRegion.from_labelled_mesh(lm, list(task.parts), approach=task.approach)
            cfg = SynthesisConfig(steps=args.steps, restarts=args.restarts, max_rounds=1, trials=args.trials)
            t0 = time.perf_counter()
            synth = GraspSynthesis(hand, obj, region, cfg, simulator=None)
            t1 = time.perf_counter()
            g = torch.Generator().manual_seed(0)
            from cmt_core.synthesis.contacts import initial_contacts

            poses0 = synth.initial_poses(cfg.restarts, g)
            contacts0 = initial_contacts(hand, synth.candidates, cfg.restarts, cfg.contacts, g)
            poses, contacts = synth.optimise(poses0, contacts0, cfg.steps, g)
            t2 = time.perf_counter()
            metrics, reasons = synth.evaluate(poses, contacts)
            passed = [i for i, r in enumerate(reasons) if r is None]
            t3 = time.perf_counter()
            accepted = len(passed)
            if sim is not None and passed:
                verdicts = sim.evaluate(hand, poses[passed], obj.mesh, protocol="lift", seed=0, trials=args.trials)
                accepted = sum(v.success for v in verdicts)
            t4 = time.perf_counter()
            row = {
                "category": cat, "task": task.name, "attempted": cfg.restarts, "passed_filters": len(passed),
                "accepted": accepted, "yield": accepted / cfg.restarts,
                "setup_s": t1 - t0, "optimise_s": t2 - t1, "filters_s": t3 - t2, "simulate_s": t4 - t3,
                "s_per_step_restart": (t2 - t1) / (cfg.steps * cfg.restarts),
                "sim_s_per_grasp": (t4 - t3) / max(1, len(passed)),
                "rejected": {r: reasons.count(r) for r in sorted({r for r in reasons if r})},
            }
            rows.append(row)
            print(f"  {hname:>10} {cat:>16}/{task.name:<14} yield {accepted:2d}/{cfg.restarts} "
                  f"(filters {len(passed):2d}) optimise {row['optimise_s']:6.1f} s "
                  f"({1000 * row['s_per_step_restart']:.2f} ms/step/restart) sim {row['simulate_s']:5.1f} s "
                  f"rejected {row['rejected']}", flush=True)
        total_t = sum(r["setup_s"] + r["optimise_s"] + r["filters_s"] + r["simulate_s"] for r in rows)
        att = sum(r["attempted"] for r in rows)
        acc = sum(r["accepted"] for r in rows)
        summary = {
            "rows": rows, "attempted": att, "accepted": acc, "yield": acc / att if att else 0.0,
            "attempted_per_s": att / total_t, "accepted_per_s": acc / total_t,
            "s_per_step_restart": sum(r["optimise_s"] for r in rows) / (args.steps * att),
        }
        report["hands"][hname] = summary
        print(f"{hname}: {att / total_t:.3f} grasps attempted/s, {acc / total_t:.3f} accepted/s, "
              f"yield {acc}/{att} = {summary['yield']:.2f} ({sim_label})", flush=True)

    if not args.no_estimate:
        report["estimate"] = estimate_default(registry, hands, args, sim_name)
    if args.json:
        json.dump(report, sys.stdout, indent=1, default=float)
        print()
    return 0


def estimate_default(registry, hands, args, sim_name) -> dict:
    """Build one ``default``-profile work item per sampled category (first hand), time it,
    and extrapolate to the whole ``default`` build."""
    from cmt_core.data.categories import category_names
    from cmt_core.data.dataset import PROFILES, DatasetBuilder
    from cmt_core.data.tasks import tasks_for

    prof = PROFILES["default"]
    hand = hands[0]
    tmp = Path(tempfile.mkdtemp(prefix="cmt_bench_default_"))
    times, sizes, pairs = [], [], []
    try:
        for cat in args.estimate_categories:
            out = tmp / cat
            b = DatasetBuilder(out, prof, [hand], registry=registry, simulator=sim_name, categories=[cat], progress=False)
            item = b.plan()[0]
            t0 = time.perf_counter()
            rec = b.run_item(item)
            dt = time.perf_counter() - t0
            size = sum(p.stat().st_size for p in out.rglob("*") if p.is_file())
            times.append(dt)
            sizes.append(size)
            pairs.append(len(rec["pairs"]))
            print(f"  default item {item.id}: {dt:.0f} s, {size / 1e6:.2f} MB, {len(rec['pairs'])} pairs "
                  f"(template kept {rec.get('template', {}).get('kept')})", flush=True)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    n_items = sum(min(len(tasks_for(c)), prof.tasks or 99) for c in category_names())
    mean_t = sum(times) / len(times)
    # objects and clouds are shared by the tasks of a category: the first item pays for them,
    # so the per-item figure above over-counts slightly for the second task
    est = {
        "hand": hand, "items_per_hand": n_items, "mean_item_s": mean_t,
        "build_hours_per_hand": n_items * mean_t / 3600,
        "size_gb_per_hand": n_items * (sum(sizes) / len(sizes)) / 1e9,
        "pairs_per_hand": n_items * (sum(pairs) / len(pairs)),
    }
    print(f"default profile estimate ({hand}, {prof.targets} targets, {prof.grasps} grasps per task, "
          f"{n_items} items): {est['build_hours_per_hand']:.2f} h on this machine, "
          f"{est['size_gb_per_hand'] * 1000:.0f} MB, ~{est['pairs_per_hand']:.0f} pairs per hand", flush=True)
    return est


if __name__ == "__main__":
    sys.exit(main())
