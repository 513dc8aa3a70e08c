"""Grasp recovery speed per hand: 1 and 64 poses optimised for 200 steps.

    python benchmarks/bench_recovery.py [--hands shadowhand inspire mano] [--steps 200]

Maps come from constructive grasps on a 6 cm cylinder; each batch is B restarts of one
grasp (B = 1 and 64), so the figure is seconds per call and per optimised pose.
"""

from __future__ import annotations

import argparse
import time

import torch
import trimesh

from cmt_core import build_registry
from cmt_core.maps import maps_from_hand
from cmt_core.objects.cloud import ObjectCloud
from cmt_core.recovery import GraspRecovery, RecoveryConfig, constructive_grasp
from cmt_core.recovery.from_maps import build_targets


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--hands", nargs="*", default=None)
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--batch", nargs="*", type=int, default=[1, 64])
    args = ap.parse_args()
    reg = build_registry()
    cloud = ObjectCloud.from_mesh(trimesh.creation.cylinder(radius=0.03, height=0.10, sections=48), 2048, seed=0)
    t0 = time.perf_counter()
    sdf = cloud.sdf("grid", resolution=64)
    print(f"torch {torch.__version__}, threads {torch.get_num_threads()}; grid SDF built in {time.perf_counter() - t0:.1f} s")
    print(f"{'hand':<12}{'B':>5}{'steps':>7}{'s/call':>9}{'s/pose':>9}{'ms/step':>9}")
    for name in args.hands or reg.hand_names():
        hand = reg.load_hand(name)
        pose = constructive_grasp(hand, sdf, cloud.points, torch.tensor([[1.0, 0.0, 0.0]]))
        with torch.no_grad():
            maps = maps_from_hand(hand, hand.forward(pose), cloud.points, cloud.normals)
        targets, _ = build_targets(hand, cloud.points, cloud.normals, maps.contact, maps.part, maps.direction)
        for b in args.batch:
            rec = GraspRecovery(hand, RecoveryConfig(steps=args.steps, restarts=b))
            t = time.perf_counter()
            rec.recover(targets, sdf)
            dt = time.perf_counter() - t
            print(f"{name:<12}{b:>5}{args.steps:>7}{dt:>9.2f}{dt / b:>9.3f}{dt / args.steps * 1000:>9.1f}")


if __name__ == "__main__":
    main()
