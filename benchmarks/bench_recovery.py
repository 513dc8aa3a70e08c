"""Grasp recovery speed per hand: 1 and 64 poses optimised for 200 steps.

    python benchmarks/bench_recovery.py [--hands shadowhand inspire mano] [--steps 200]

Maps come from constructive grasps on a 6 cm cylinder; each batch is B restarts of one
grasp (B = 1 and 64), so the figure is seconds per call and per optimised pose: the median
of ``--repeat`` calls, and the fastest of them (shared machines vary by 10–30 % from run to
run).

A second table times the nearest-hand-point search that recovery runs every
``nearest_refresh`` steps (64 poses around the grasp × 512 object points): the exhaustive
search against the clustered one recovery uses, in the same process, with their ratio and
the share of rows the clustered search had to look at beyond its first clusters.
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch
import trimesh

from cmt_core import build_registry
from cmt_core.maps import maps_from_hand
from cmt_core.maps.clustered_search import FAR_CUTOFF, clustered_search_for
from cmt_core.maps.contact import aligned_distance, nearest_hand_point
from cmt_core.objects.cloud import ObjectCloud
from cmt_core.recovery import GraspRecovery, RecoveryConfig, constructive_grasp
from cmt_core.recovery.from_maps import build_targets
from cmt_core.recovery.init import perturb


def median_ms(fn, repeats: int = 5) -> float:
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times) * 1000


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--hands", nargs="*", default=None)
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--batch", nargs="*", type=int, default=[1, 64])
    ap.add_argument("--repeat", type=int, default=3, help="calls per case; the table shows their median and the fastest")
    ap.add_argument("--energy", choices=["paper", "physics"], default="paper",
                    help="recovery energy (default paper, the figures in docs/performance.md; physics adds its terms)")
    args = ap.parse_args()
    reg = build_registry()
    cloud = ObjectCloud.from_mesh(trimesh.creation.cylinder(radius=0.03, height=0.10, sections=48), 2048, seed=0)
    t0 = time.perf_counter()
    sdf = cloud.sdf("grid", resolution=64)
    print(f"torch {torch.__version__}, threads {torch.get_num_threads()}; grid SDF built in {time.perf_counter() - t0:.1f} s")
    print(f"{'hand':<12}{'B':>5}{'steps':>7}{'s/call':>9}{'fastest':>9}{'s/pose':>9}{'ms/step':>9}")
    grasps = {}
    for name in args.hands or reg.hand_names():
        hand = reg.load_hand(name)
        pose = constructive_grasp(hand, sdf, cloud.points, torch.tensor([[1.0, 0.0, 0.0]]))
        with torch.no_grad():
            maps = maps_from_hand(hand, hand.forward(pose), cloud.points, cloud.normals)
        targets, _ = build_targets(hand, cloud.points, cloud.normals, maps.contact, maps.part, maps.direction)
        for b in args.batch:
            rec = GraspRecovery(hand, RecoveryConfig.preset(args.energy, steps=args.steps, restarts=b,
                                                            select_object_penetration=True))
            times = []
            for _ in range(args.repeat):
                t = time.perf_counter()
                rec.recover(targets, sdf)
                times.append(time.perf_counter() - t)
            dt = statistics.median(times)
            print(f"{name:<12}{b:>5}{args.steps:>7}{dt:>9.2f}{min(times):>9.2f}{dt / b:>9.3f}{dt / args.steps * 1000:>9.1f}")
        grasps[name] = (hand, pose)

    print("\nnearest hand point, 64 poses x 512 object points (ms per call)")
    print(f"{'hand':<12}{'exhaustive':>11}{'clustered':>10}{'speed-up':>9}{'clusters':>9}{'beyond first':>13}")
    o, n = cloud.points[None, :512].expand(64, -1, -1), cloud.normals[None, :512].expand(64, -1, -1)
    for name, (hand, pose) in grasps.items():
        poses = perturb(pose.repeat(64, 1), hand, 0.2, 0.01, torch.Generator().manual_seed(0))
        with torch.no_grad():
            h = hand.forward(poses).surface_points
        search = clustered_search_for(hand)
        full = median_ms(lambda: nearest_hand_point(o, n, h))
        fast = median_ms(lambda: search(o, n, h))
        d_fast, _ = aligned_distance(o, n, h, nearest=search(o, n, h))
        d_full, _ = aligned_distance(o, n, h, nearest=nearest_hand_point(o, n, h))
        near = d_full < FAR_CUTOFF  # beyond the cutoff any far point is an equally good answer
        same = bool(torch.allclose(d_fast[near], d_full[near], atol=1e-6))
        print(f"{name:<12}{full:>11.0f}{fast:>10.0f}{full / fast:>8.1f}x{search.num_clusters:>9}"
              f"{search.last_fallback_fraction:>12.1%}{'' if same else '  (answers differ!)'}")


if __name__ == "__main__":
    main()
