"""Speed of cmt_core.vec3's 3-vector reductions against torch's own reductions.

    python benchmarks/bench_vec3.py                     # (64, 512, 3), one and two threads
    python benchmarks/bench_vec3.py --shape 8 1024 3 --threads 1

Each row is the best of 7 rounds of 200 calls (ms per call) of a dot product and a length
over the last axis, as torch's reduction and as cmt's product with ones (``dot3``, ``norm3``).
"""

from __future__ import annotations

import argparse
import sys
import timeit
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from cmt_core.vec3 import dot3, norm3  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--shape", type=int, nargs="+", default=[64, 512, 3], help="tensor shape, last axis 3")
    p.add_argument("--threads", type=int, nargs="+", default=[1, 2], help="torch thread counts")
    args = p.parse_args(argv)
    if args.shape[-1] != 3 or min(args.shape) < 1:
        p.error(f"--shape must end in 3 and be positive, got {args.shape}")
    torch.manual_seed(0)
    a, b = torch.randn(*args.shape), torch.randn(*args.shape)
    cases = {
        "(a * b).sum(-1)": lambda: (a * b).sum(-1),
        "dot3(a, b)": lambda: dot3(a, b),
        "linalg.vector_norm(a, dim=-1)": lambda: torch.linalg.vector_norm(a, dim=-1),
        "norm3(a)": lambda: norm3(a),
    }
    print(f"shape {tuple(args.shape)}, torch {torch.__version__}")
    print(f"{'threads':<9}{'reduction':<32}{'ms':>8}")
    for threads in args.threads:
        torch.set_num_threads(threads)
        for name, fn in cases.items():
            fn()
            ms = min(timeit.repeat(fn, number=200, repeat=7)) / 200 * 1e3
            print(f"{threads:<9}{name:<32}{ms:>8.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
