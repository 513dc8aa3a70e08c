"""Convex decomposition of object meshes for PhysX (coacd), cached on disk by mesh hash.

PhysX simulates a dynamic body only with convex shapes. The object's collision pieces are,
in this order (:func:`object_pieces`; its second value names the source):

1. ``"given"``: the convex pieces the user gave (``mesh.metadata["convex_pieces"]``, set by
   ``cmt evaluate`` for a multi-body OBJ or a folder of hull meshes), used as they are;
2. ``"convex mesh"``: a watertight convex mesh is its own hull;
3. ``"convex components"``: a mesh whose connected components are each convex (an already
   decomposed object loaded as one mesh) keeps those components;
4. ``"coacd"``: otherwise CoACD (Wei et al. 2022) splits it into a few convex parts.

Only 4 is an approximation; the backends report how deep the hand reaches into these
pieces next to the mesh-based penetration, so a difference between the two is visible.

Cache: ``$CMT_CACHE_DIR/coacd`` or ``~/.cache/cmt/coacd``, one ``.npz`` per (mesh content,
settings) with the parts' vertices; written atomically, so parallel workers may share it.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from cmt_core.errors import MeshError
from cmt_core.sim.pieces import convex_components

CACHE_ENV = "CMT_CACHE_DIR"


@dataclass(frozen=True)
class DecompositionSettings:
    """CoACD settings: coarser than CoACD's defaults (threshold 0.05, unbounded hulls,
    150 MCTS iterations) because grasp evaluation needs a few faithful parts, not many
    (a mug: about 8 parts in 5 s instead of 20 in 60 s)."""

    threshold: float = 0.08  #: concavity tolerance (fraction of the mesh size)
    max_convex_hull: int = 8  #: at most this many parts
    resolution: int = 1000  #: surface samples for the concavity metric
    preprocess_resolution: int = 40  #: voxel resolution of the manifold pre-pass
    mcts_iterations: int = 60
    mcts_nodes: int = 12
    seed: int = 0


def cache_dir() -> Path:
    root = os.environ.get(CACHE_ENV)
    base = Path(root) if root else Path.home() / ".cache" / "cmt"
    return base / "coacd"


def _key(digest: str, settings: DecompositionSettings) -> str:
    blob = json.dumps(asdict(settings), sort_keys=True).encode()
    return f"{digest[:24]}-{hashlib.sha1(blob).hexdigest()[:12]}"


def object_pieces(geometry, settings: DecompositionSettings = DecompositionSettings()) -> tuple[list[np.ndarray], str]:
    """(convex pieces, source) of ``geometry``; see the module docstring for the order."""
    if geometry.pieces:
        return [np.asarray(p, dtype=np.float64) for p in geometry.pieces], "given"
    mesh = geometry.mesh
    if geometry.watertight and mesh.is_convex:
        return [np.asarray(mesh.vertices, dtype=np.float64)], "convex mesh"
    comps = convex_components(mesh)
    if comps is not None:
        return comps, "convex components"
    return convex_parts(geometry, settings), "coacd"


def convex_parts(geometry, settings: DecompositionSettings = DecompositionSettings()) -> list[np.ndarray]:
    """Vertices (V_k, 3) of each convex part of ``geometry.mesh`` (object frame, metres).

    ``geometry``: a :class:`~cmt_core.sim.object_geometry.ObjectGeometry`. Runs CoACD on a
    non-convex mesh (cached by content hash); raises :class:`MeshError` when the mesh cannot
    be decomposed.
    """
    mesh = geometry.mesh
    if geometry.watertight and mesh.is_convex:
        return [np.asarray(mesh.vertices, dtype=np.float64)]
    path = cache_dir() / f"{_key(geometry.digest, settings)}.npz"
    if path.is_file():
        try:
            with np.load(path) as data:
                return [data[k] for k in sorted(data.files, key=lambda s: int(s[1:]))]
        except (OSError, ValueError, KeyError):
            pass  # a corrupt entry is recomputed below
    import time

    from cmt_core.progress import note

    note(
        f"convex decomposition of the object for the physics (coacd, {len(mesh.faces)} faces; usually 5-40 s, "
        f"once per object, then cached in {cache_dir()}) ..."
    )
    t0 = time.perf_counter()
    parts = _run_coacd(mesh, settings)
    note(f"convex decomposition done: {len(parts)} convex parts in {time.perf_counter() - t0:.1f} s")
    from cmt_core.io import atomic_write

    atomic_write(path, lambda fh: np.savez(fh, **{f"p{i}": p for i, p in enumerate(parts)}))
    return parts


def _run_coacd(mesh, settings: DecompositionSettings) -> list[np.ndarray]:
    import coacd

    coacd.set_log_level("error")
    try:
        result = coacd.run_coacd(
            coacd.Mesh(np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces, dtype=np.int64)),
            threshold=settings.threshold,
            max_convex_hull=settings.max_convex_hull,
            resolution=settings.resolution,
            preprocess_resolution=settings.preprocess_resolution,
            mcts_iterations=settings.mcts_iterations,
            mcts_nodes=settings.mcts_nodes,
            seed=settings.seed,
        )
    except Exception as exc:  # coacd raises RuntimeError on meshes it cannot process
        raise MeshError(f"convex decomposition (coacd) failed: {exc}") from exc
    parts = []
    for verts, _faces in result:
        v = np.asarray(verts, dtype=np.float64)
        if v.shape[0] >= 4 and np.isfinite(v).all() and np.ptp(v, axis=0).min() > 1e-6:
            parts.append(v)
    if not parts:
        raise MeshError("convex decomposition (coacd) produced no usable part; is the mesh degenerate?")
    return parts


def hull_planes(parts: list[np.ndarray]) -> list[np.ndarray]:
    """(F_k, 4) outward plane equations ``n·x + d`` (unit n) of each part's convex hull."""
    from scipy.spatial import ConvexHull

    return [ConvexHull(np.asarray(p, dtype=np.float64)).equations for p in parts]


def depth_inside(points: np.ndarray, planes: list[np.ndarray]) -> np.ndarray:
    """(n,) how deep each point lies inside the union of the convex parts (m; 0 outside)."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    depth = np.zeros(points.shape[0])
    for eq in planes:
        d = -(points @ eq[:, :3].T + eq[:, 3]).max(axis=1)  # > 0 inside this part
        depth = np.maximum(depth, d)
    return depth
