"""Published grasps judged by cmt's simulators: success per preset and backend.

    python benchmarks/imported_grasps.py DIR_OR_FILES... [--per-file 8] [--presets dexgraspnet cmt dexgraspbench]
        [--simulators sapien geometry] [--shift 0.5] [--workers 2] [--out results.json]

Takes grasp files written by ``cmt import`` (a folder is searched for ``*.json``), keeps
``--per-file`` evenly spaced grasps of each file (0: all), evaluates them under every preset
with every simulator, and prints per dataset and preset the success rate with its 95 %
Wilson interval, and for each pair of simulators the share of grasps with the same verdict.
With ``--out`` every grasp's verdict, displacements and contacts are written too (what the
failure analysis in docs/simulation.md reads).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np


def pick(n: int, k: int, shift: float = 0.0) -> list[int]:
    """``k`` evenly spaced indices of ``n`` (all for k = 0), moved by ``shift`` spacings (0–1)."""
    if k <= 0 or k >= n:
        return list(range(n))
    step = (n - 1) / (k - 1) if k > 1 else 0.0
    return sorted({min(n - 1, int(round(x + shift * step))) for x in np.linspace(0, n - 1, k)})


def main() -> int:
    from cmt_core.intervals import wilson_interval
    from cmt_core.sim.object_mesh import changed_limits, load_object_mesh, simulator_options
    from cmt_core.grasp_file import load_grasp_file
    from cmt_core.plugins import build_registry
    from cmt_core.sim.parallel import EvaluationJob, evaluate_parallel
    from cmt_core.sim.physics import get_preset

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("paths", nargs="+", type=Path)
    ap.add_argument("--per-file", type=int, default=8)
    ap.add_argument("--shift", type=float, default=0.0, help="move the picked indices by this fraction of their spacing (another sample)")
    ap.add_argument("--presets", nargs="+", default=["dexgraspnet", "cmt", "dexgraspbench"])
    ap.add_argument("--simulators", nargs="+", default=["sapien", "geometry"])
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--out", type=Path)
    args = ap.parse_args()

    files = []
    for p in args.paths:
        files.extend(sorted(p.glob("*.json")) if p.is_dir() else [p])
    registry = build_registry()
    rows = []
    for f in files:
        gs = load_grasp_file(f)
        hand = registry.load_hand(gs.hand)
        idx = pick(len(gs.grasps), args.per_file, args.shift)
        poses = gs.poses(hand)[idx]
        mesh = load_object_mesh(gs)
        dataset = gs.extra.get("source", {}).get("dataset", "?")
        for preset_name in args.presets:
            preset = get_preset(preset_name)
            protocol = preset.make_protocol()
            for sim in args.simulators:
                spec = registry.choose_simulator(sim)[0]
                job = EvaluationJob(hand=hand.name, simulator=sim, protocol=protocol.name, seed=0, trials=protocol.trials,
                                    simulator_options=simulator_options(spec, preset), protocol_options=changed_limits(protocol))
                res = evaluate_parallel(registry, job, poses, mesh, workers=args.workers, chunk=4, hand=hand)
                for i, r in zip(idx, res):
                    src = gs.grasps[i]
                    rows.append({
                        "dataset": dataset, "file": f.name, "index": i, "preset": preset_name, "simulator": sim,
                        "success": bool(r.success), "error": r.error, "penetration_mm": r.penetration * 1000,
                        "held": r.extras.get("held"), "displacements": r.displacements,
                        "contacts_at_end": r.extras.get("contacts_at_end"), "contacts": r.contacts,
                        "rotations": r.extras.get("rotations"), "skipped": r.extras.get("skipped"),
                    })
                ok = sum(r.success for r in res)
                print(f"{f.name} {preset_name:13s} {sim:8s} {ok}/{len(res)}", file=sys.stderr, flush=True)
    if args.out:
        args.out.write_text(json.dumps(rows, indent=1) + "\n")
    print("| dataset | preset | " + " | ".join(f"{s} SR [95 % CI]" for s in args.simulators) + " | same verdict | n |")
    print("|---|---|" + "---|" * len(args.simulators) + "---|---|")
    for dataset in sorted({r["dataset"] for r in rows}):
        for preset_name in args.presets:
            cells, verdicts = [], {}
            for sim in args.simulators:
                sel = [r for r in rows if r["dataset"] == dataset and r["preset"] == preset_name and r["simulator"] == sim]
                k, n = sum(r["success"] for r in sel), len(sel)
                lo, hi = wilson_interval(k, n) if n else (float("nan"), float("nan"))
                cells.append(f"{k / max(n, 1):.3f} [{lo:.2f}, {hi:.2f}]")
                verdicts[sim] = {(r["file"], r["index"]): r["success"] for r in sel}
            sims = list(verdicts)
            same = "-"
            if len(sims) >= 2:
                keys = verdicts[sims[0]].keys() & verdicts[sims[1]].keys()
                same = f"{np.mean([verdicts[sims[0]][k] == verdicts[sims[1]][k] for k in keys]):.3f}" if keys else "-"
            n = len(verdicts[sims[0]]) if sims else 0
            print(f"| {dataset} | {preset_name} | " + " | ".join(cells) + f" | {same} | {n} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
