"""Convex decomposition of object meshes for PhysX (coacd), cached on disk by mesh hash.

PhysX simulates a dynamic body only with convex shapes, so a non-convex object is split
by CoACD (Wei et al. 2022) into a few convex parts. A mesh that is already convex is used
as its own hull without running CoACD (exact, and instant).

Cache: ``$CMT_CACHE_DIR/coacd`` or ``~/.cache/cmt/coacd``, one ``.npz`` per (mesh content,
settings) with the parts' vertices; written atomically, so parallel workers may share it.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from cmt_core.errors import MeshError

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


def convex_parts(geometry, settings: DecompositionSettings = DecompositionSettings()) -> list[np.ndarray]:
    """Vertices (V_k, 3) of each convex part of ``geometry.mesh`` (object frame, metres).

    ``geometry``: a :class:`~cmt_core.sim.object_geometry.ObjectGeometry`. Raises
    :class:`MeshError` when the mesh cannot be decomposed.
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
    from cmt_core.progress import note

    note(f"convex decomposition of the object for the physics (coacd; once per object, then cached in {cache_dir()})")
    parts = _run_coacd(mesh, settings)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".npz.tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez(f, **{f"p{i}": p for i, p in enumerate(parts)})
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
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
