"""Signed-distance accuracy and speed of cmt's object SDFs against trimesh's exact one.

    python benchmarks/bench_sdf.py                 # YCB meshes from ../shared, else generated shapes
    python benchmarks/bench_sdf.py --json          # machine-readable
    python benchmarks/bench_sdf.py --objects 013_apple 048_hammer --threads 1

For each object: 2048 queries within 2 cm of the surface (surface samples moved along the
normal by U(−2, 2) cm, plus 2 mm jitter) and 2048 uniform in the bounding box padded by
5 cm. Reference: ``-trimesh.proximity.signed_distance`` (trimesh is positive inside).
Reported: mean |error| within 2 cm of the surface (mm), p99 |error|, sign accuracy (points
farther than 0.1 mm from the surface), and speed: ms per 2048 queries, ms per 64×1024
batched queries (forward, and forward + backward), with the speed-up over trimesh.
Trimesh's sign is only meaningful on watertight meshes, so only those are used.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import torch
import trimesh

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from cmt_core.objects import GridSDF, MeshSDF, MeshWarning, ObjectCloud, PointCloudSDF  # noqa: E402

YCB = ROOT.parent / "shared" / "reference" / "objects" / "ycb"
DEFAULT_YCB = ["003_cracker_box", "013_apple", "019_pitcher_base", "029_plate", "033_spatula", "048_hammer"]


def timed(fn, repeats: int) -> tuple[float, object]:
    """Median wall time (s) of ``repeats`` calls, and the last result."""
    times, out = [], None
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times), out


def load_meshes(names: list[str] | None) -> dict[str, trimesh.Trimesh]:
    meshes = {}
    if YCB.exists():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", MeshWarning)
            for name in names or DEFAULT_YCB:
                cloud = ObjectCloud.from_file(YCB / name / "nontextured.stl", 256)
                if cloud.mesh.is_watertight:
                    meshes[name] = cloud.mesh
                else:
                    print(f"skipping {name}: not watertight (trimesh's reference sign is unreliable)")
    if not meshes:
        print(f"({YCB} not found: generated shapes)")
        meshes = {
            "box": trimesh.creation.box((0.1, 0.06, 0.04)),
            "sphere": trimesh.creation.icosphere(4, 0.05),
            "torus": trimesh.creation.torus(0.05, 0.015),
        }
    return meshes


def queries(mesh: trimesh.Trimesh, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    pts, face = trimesh.sample.sample_surface(mesh, 2048, seed=seed)
    near = pts + mesh.face_normals[face] * rng.uniform(-0.02, 0.02, (2048, 1)) + rng.normal(0, 0.002, (2048, 3))
    lo, hi = mesh.bounds
    box = rng.uniform(lo - 0.05, hi + 0.05, (2048, 3))
    return near, box


def accuracy(got: np.ndarray, ref: np.ndarray) -> dict:
    err = np.abs(got - ref)
    near = np.abs(ref) < 0.02
    decided = np.abs(ref) > 1e-4
    return {
        "mean_abs_err_mm_within_2cm": float(err[near].mean() * 1e3),
        "p99_abs_err_mm_within_2cm": float(np.percentile(err[near], 99) * 1e3),
        "max_abs_err_mm_within_2cm": float(err[near].max() * 1e3),
        "sign_accuracy": float((np.sign(got) == np.sign(ref))[decided].mean()),
    }


def bench_object(name: str, mesh: trimesh.Trimesh, repeats: int, grid_resolution: int) -> dict:
    near, box = queries(mesh)
    q_all = np.concatenate([near, box])
    t_ref, ref_near = timed(lambda: -trimesh.proximity.signed_distance(mesh, near), 1)
    ref_box = -trimesh.proximity.signed_distance(mesh, box)
    ref = np.concatenate([ref_near, ref_box])
    q2048 = torch.tensor(near, dtype=torch.float32)
    rng = np.random.default_rng(1)
    batch = torch.tensor(np.concatenate([near] * 32) + rng.normal(0, 0.001, (65536, 3)), dtype=torch.float32).view(64, 1024, 3)

    row = {"object": name, "faces": int(len(mesh.faces)), "trimesh_ms_per_2048": t_ref * 1e3}
    t_build, sdf = timed(lambda: MeshSDF(mesh), 1)
    cloud_pts, cloud_face = trimesh.sample.sample_surface(mesh, 20000, seed=2)
    methods = {"mesh": (sdf, t_build)}
    t_grid, grid = timed(lambda: GridSDF(sdf, mesh.bounds, resolution=grid_resolution), 1)
    methods[f"grid{grid_resolution}"] = (grid, t_grid)
    t_pc, pc = timed(lambda: PointCloudSDF(cloud_pts, mesh.face_normals[cloud_face]), 1)
    methods["points20k"] = (pc, t_pc)
    for key, (fn, t_b) in methods.items():
        got = fn(torch.tensor(q_all, dtype=torch.float32)).detach().numpy()
        t_2048, _ = timed(lambda: fn(q2048), repeats)
        t_batch, _ = timed(lambda: fn(batch), max(1, repeats // 2))

        def fwd_bwd():
            q = batch.clone().requires_grad_(True)
            fn(q).sum().backward()
            return q.grad

        t_grad, grad = timed(fwd_bwd, max(1, repeats // 2))
        row[key] = {
            **accuracy(got, ref),
            "build_s": t_b,
            "ms_per_2048": t_2048 * 1e3,
            "ms_per_64x1024": t_batch * 1e3,
            "ms_per_64x1024_fwd_bwd": t_grad * 1e3,
            "speedup_vs_trimesh_2048": t_ref / t_2048,
            "grad_finite": bool(torch.isfinite(grad).all()),
        }
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--objects", nargs="*", help="YCB object names (default: 6 watertight ones)")
    parser.add_argument("--repeats", type=int, default=5, help="timing repeats (median is reported)")
    parser.add_argument("--grid-resolution", type=int, default=96)
    parser.add_argument("--threads", type=int, help="torch.set_num_threads (1 is faster on a busy machine)")
    parser.add_argument("--json", action="store_true", help="print one JSON document instead of a table")
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    info = {"torch_threads": torch.get_num_threads(), "cpu_count": os.cpu_count(), "load_average_1min": load}
    rows = [bench_object(n, m, args.repeats, args.grid_resolution) for n, m in load_meshes(args.objects).items()]
    if args.json:
        print(json.dumps({"machine": info, "objects": rows}, indent=2))
        return
    print(f"torch threads {info['torch_threads']}, {info['cpu_count']} CPUs, load average {load:.1f}")
    header = (f"{'object':18s} {'method':10s} {'mean err':>9s} {'p99 err':>8s} {'sign':>7s} {'build':>6s} "
              f"{'ms/2048':>8s} {'trimesh':>8s} {'×':>6s} {'ms/64×1024':>11s} {'+backward':>10s}")
    print(header)
    print("-" * len(header))
    for row in rows:
        for key in [k for k in row if isinstance(row[k], dict)]:
            r = row[key]
            print(f"{row['object']:18s} {key:10s} {r['mean_abs_err_mm_within_2cm']:7.4f}mm {r['p99_abs_err_mm_within_2cm']:6.3f}mm "
                  f"{r['sign_accuracy'] * 100:6.2f}% {r['build_s']:5.2f}s {r['ms_per_2048']:8.1f} "
                  f"{row['trimesh_ms_per_2048']:8.1f} {r['speedup_vs_trimesh_2048']:6.1f} {r['ms_per_64x1024']:11.1f} "
                  f"{r['ms_per_64x1024_fwd_bwd']:10.1f}")


if __name__ == "__main__":
    main()
