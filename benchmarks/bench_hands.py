"""Forward kinematics + surface points (+ backward) per registered hand.

    python benchmarks/bench_hands.py [--hands shadowhand inspire] [--batch 1 64 512] [--repeat 20]

Prints milliseconds per call for forward only and forward + backward, and the ratio of
the hand's forward to pytorch-kinematics' bare FK on the same URDF where there is one.
"""

from __future__ import annotations

import argparse
import time

import torch

from cmt_core import build_registry
from cmt_core.testing import random_pose


def timed(fn, repeat: int) -> float:
    fn()  # warm-up
    t0 = time.perf_counter()
    for _ in range(repeat):
        fn()
    return (time.perf_counter() - t0) / repeat * 1000


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--hands", nargs="*", default=None)
    ap.add_argument("--batch", nargs="*", type=int, default=[1, 64, 512])
    ap.add_argument("--repeat", type=int, default=20)
    ap.add_argument("--surface-points", type=int, default=1024)
    args = ap.parse_args()
    reg = build_registry()
    names = args.hands or reg.hand_names()
    print(f"torch {torch.__version__}, threads {torch.get_num_threads()}")
    print(f"{'hand':<12}{'B':>6}{'P':>6}{'fwd ms':>10}{'fwd+bwd ms':>12}{'pk FK ms':>10}{'ratio':>8}")
    for name in names:
        hand = reg.load_hand(name, surface_points=args.surface_points)
        for b in args.batch:
            pose = random_pose(hand, b).requires_grad_(True)

            def fwd():
                with torch.no_grad():
                    hand.forward(pose)

            def fwd_bwd():
                s = hand.forward(pose)
                (s.surface_points.sum() + s.keypoints.sum()).backward()

            f = timed(fwd, args.repeat)
            fb = timed(fwd_bwd, args.repeat)
            pk_ms, ratio = "-", "-"
            chain = getattr(hand, "chain", None)
            if chain is not None:
                full = hand.expand_joints(pose[:, 9:].detach())

                def bare():
                    with torch.no_grad():
                        chain.forward_kinematics(full)

                base = timed(bare, args.repeat)
                pk_ms, ratio = f"{base:.2f}", f"{f / base:.2f}"
            print(f"{name:<12}{b:>6}{hand.num_surface_points:>6}{f:>10.2f}{fb:>12.2f}{pk_ms:>10}{ratio:>8}")


if __name__ == "__main__":
    main()
