"""Simulator throughput and SAPIEN–geometry agreement (not a test).

    python benchmarks/bench_simulators.py [--hands gripper3 shadowhand] [--grasps 300]
        [--throughput-grasps 16] [--lift-trials 3] [--workers 2] [--json out.json]

1. **Throughput**: trials per second of every available simulator under both protocols,
   with 1 and 2 worker processes (``cmt_core.sim.parallel.EvaluationPool``; the pool's
   start-up, which imports torch and loads the hand in each worker, is timed separately).
2. **Agreement**: SAPIEN's and the geometry backend's grasp verdicts on ``--grasps`` random
   perturbations of each hand's reference pinch of a 3.5 cm box (Gaussian: root 2 mm per
   axis and 0.03 rad, joints 0.05 rad), as a confusion matrix per protocol, for all grasps and for
   the grasps within the penetration limit (which both backends fail without further ado).

Grasps, trial rotations and every verdict are seeded, so a rerun gives the same matrices.
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import numpy as np
import torch

from cmt_core import build_registry
from cmt_core.sim.parallel import EvaluationJob, EvaluationPool, evaluate_chunked
from cmt_core.testing.pinch import box_mesh, perturb_poses, pinch_grasp

HALF = 0.0175
SIM_MODULES = ("cmt_plugins.simulators.sapien_sim", "cmt_plugins.simulators.geometry")


def registry():
    """The full registry, with cmt's simulator plugins added if they are not entry points yet."""
    import importlib

    reg = build_registry()
    missing = [importlib.import_module(m) for m, n in zip(SIM_MODULES, ("sapien", "geometry")) if n not in reg.simulator_names()]
    return build_registry(plugins=missing) if missing else reg


def grasps_for(hand, count: int, seed: int) -> torch.Tensor:
    pg = pinch_grasp(hand, HALF)
    return torch.cat([pg.pose, perturb_poses(hand, pg.pose, count - 1, translation=0.002, rotation=0.03, joints=0.05, seed=seed)])


def throughput(reg, hand, poses, sims, trials_lift, workers_list, mesh) -> list[dict]:
    rows = []
    for sim_name in sims:
        for protocol in ("lift", "six_directions"):
            trials = trials_lift if protocol == "lift" else None
            for workers in workers_list:
                job = EvaluationJob(hand=hand.name, simulator=sim_name, protocol=protocol, trials=trials)
                startup = 0.0
                if workers == 1:
                    sim = reg.load_simulator(sim_name)
                    sim.evaluate(hand, poses[:1], mesh, protocol=protocol, trials=trials)  # warm caches
                    t0 = time.perf_counter()
                    res = evaluate_chunked(sim, hand, poses, mesh, protocol=protocol, trials=trials)
                    wall = time.perf_counter() - t0
                else:
                    t0 = time.perf_counter()
                    with EvaluationPool(reg, job, mesh, workers=workers, chunk=max(1, len(poses) // (2 * workers))) as pool:
                        pool.warm_up()
                        startup = time.perf_counter() - t0
                        t1 = time.perf_counter()
                        res = pool.evaluate(poses)
                        wall = time.perf_counter() - t1
                n_trials = sum(r.trials for r in res)
                simulated = sum(1 for r in res for d in r.displacements if d is not None) if sim_name == "sapien" else n_trials
                rows.append(
                    dict(
                        hand=hand.name, simulator=sim_name, protocol=protocol, workers=workers, grasps=len(res),
                        trials=n_trials, simulated_trials=simulated, seconds=wall, startup_s=startup,
                        trials_per_s=n_trials / wall, grasps_per_s=len(res) / wall,
                    )
                )
                r = rows[-1]
                print(
                    f"{hand.name:<11}{sim_name:<9}{protocol:<15}{workers:>3}  {r['grasps']:>4} grasps {n_trials:>5} trials "
                    f"({simulated} simulated)  {wall:7.2f} s  {r['trials_per_s']:8.2f} trials/s  {r['grasps_per_s']:7.2f} grasps/s"
                    + (f"  (pool start-up {startup:.1f} s)" if workers > 1 else ""),
                    flush=True,
                )
    return rows


def agreement(reg, hand, poses, trials_lift, workers, mesh) -> list[dict]:
    rows = []
    for protocol in ("lift", "six_directions"):
        trials = trials_lift if protocol == "lift" else None
        verdicts, pens = {}, None
        for sim_name in ("sapien", "geometry"):
            job = EvaluationJob(hand=hand.name, simulator=sim_name, protocol=protocol, trials=trials)
            t0 = time.perf_counter()
            if workers > 1 and sim_name == "sapien":  # geometry is fast enough in-process
                with EvaluationPool(reg, job, mesh, workers=workers, chunk=8) as pool:
                    res = pool.evaluate(poses)
            else:
                res = evaluate_chunked(reg.load_simulator(sim_name), hand, poses, mesh, protocol=protocol, trials=trials)
            errors = [r.error for r in res if r.error]
            verdicts[sim_name] = np.array([r.success for r in res])
            verdicts[sim_name + "_trials"] = np.array([r.outcomes for r in res if not r.error])
            pens = np.array([r.penetration if r.penetration is not None else np.inf for r in res])
            print(f"  {hand.name} {protocol} {sim_name}: {len(res)} grasps in {time.perf_counter() - t0:.1f} s, {len(errors)} errors", flush=True)
        s, g = verdicts["sapien"], verdicts["geometry"]
        st, gt = verdicts["sapien_trials"], verdicts["geometry_trials"]
        limit = reg.load_simulator("geometry").max_penetration
        for subset, mask in (("all", np.ones_like(s, dtype=bool)), ("penetration<=limit", pens <= limit)):
            a, b = s[mask], g[mask]
            cm = {
                "sapien+ geometry+": int((a & b).sum()),
                "sapien+ geometry-": int((a & ~b).sum()),
                "sapien- geometry+": int((~a & b).sum()),
                "sapien- geometry-": int((~a & ~b).sum()),
            }
            n = int(mask.sum())
            row = dict(
                hand=hand.name, protocol=protocol, subset=subset, grasps=n, confusion=cm,
                agreement=float((a == b).mean()) if n else None,
                sapien_sr=float(a.mean()) if n else None, geometry_sr=float(b.mean()) if n else None,
            )
            if subset == "all" and st.shape == gt.shape:
                row["trial_agreement"] = float((st == gt).mean())
            rows.append(row)
            print(
                f"  {hand.name:<11}{protocol:<15}{subset:<20} n={n:<4} agreement={row['agreement'] if n else float('nan'):.3f}  "
                f"SR sapien={row['sapien_sr'] if n else float('nan'):.3f} geometry={row['geometry_sr'] if n else float('nan'):.3f}  "
                + "  ".join(f"[{k}]={v}" for k, v in cm.items())
                + (f"  trial agreement={row['trial_agreement']:.3f}" if "trial_agreement" in row else ""),
                flush=True,
            )
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--hands", nargs="*", default=None, help="default: every registered hand with two fingertips")
    ap.add_argument("--grasps", type=int, default=300, help="grasps per hand for the agreement")
    ap.add_argument("--throughput-grasps", type=int, default=16)
    ap.add_argument("--lift-trials", type=int, default=3, help="lift trials per grasp (the protocol's default is 10)")
    ap.add_argument("--workers", type=int, default=2, help="worker processes for the agreement runs")
    ap.add_argument("--skip-throughput", action="store_true")
    ap.add_argument("--skip-agreement", action="store_true")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", metavar="FILE", help="also write the figures here")
    args = ap.parse_args()

    torch.set_num_threads(1)
    reg = registry()
    sims = [n for n in ("sapien", "geometry") if n in reg.simulator_names() and reg.simulator_spec(n).available()[0]]
    names = args.hands or reg.hand_names()
    mesh = box_mesh(HALF)
    print(f"python {platform.python_version()}, torch {torch.__version__}, {platform.processor() or platform.machine()}, "
          f"simulators {sims}, hands {names}")
    out = {"throughput": [], "agreement": []}
    for name in names:
        hand = reg.load_hand(name)
        if len(hand.fingertip_names) < 2:
            print(f"{name}: fewer than two fingertips, skipped")
            continue
        t0 = time.perf_counter()
        poses = grasps_for(hand, max(args.grasps, args.throughput_grasps), args.seed)
        print(f"{name}: {poses.shape[0]} grasps built in {time.perf_counter() - t0:.1f} s", flush=True)
        if not args.skip_throughput:
            out["throughput"] += throughput(reg, hand, poses[: args.throughput_grasps], sims, args.lift_trials, [1, 2], mesh)
        if not args.skip_agreement and {"sapien", "geometry"} <= set(sims):
            out["agreement"] += agreement(reg, hand, poses[: args.grasps], args.lift_trials, args.workers, mesh)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
