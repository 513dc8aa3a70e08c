"""A generated object: a watertight mesh in metres with one semantic part label per face.

Saved as a mesh file (``.ply`` or ``.obj``) plus a sidecar JSON (same stem, ``.json``)
holding the category, seed, part names, per-face labels and sampled parameters. Both files
are written atomically (temporary file in the same folder, then :func:`os.replace`), the mesh
first, so a reader never sees a sidecar without its mesh.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import trimesh

from ...errors import MeshError
from ...io import atomic_write_bytes

SIDECAR_FORMAT = "cmt-labelled-mesh/1"  #: ``format`` field of the sidecar JSON
#: the mesh files a labelled mesh is saved as (its vertex and face order kept exactly); a subset
#: of the meshes cmt reads, :data:`cmt_core.file_kinds.MESH_SUFFIXES`
LABELLED_MESH_SUFFIXES = (".ply", ".obj")


@dataclass(frozen=True, eq=False)
class LabelledMesh:
    """One object instance.

    ``face_labels[f]`` is the index in ``part_names`` of face ``f``'s semantic part.
    ``params`` are the sampled generator parameters (JSON-ready: floats, ints, strings,
    booleans), enough to tell instances apart and to document them.
    """

    mesh: trimesh.Trimesh  #: watertight, metres, canonical frame of the category
    face_labels: np.ndarray  #: (F,) int64 indices into ``part_names``
    part_names: tuple[str, ...]  #: the category's part vocabulary
    category: str
    seed: int | None  #: None when generated from a caller's Generator
    params: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self):
        labels = np.asarray(self.face_labels)
        if labels.shape != (len(self.mesh.faces),):
            raise MeshError(f"face_labels has shape {labels.shape}; expected "
                            f"({len(self.mesh.faces)},), one label per face")
        if len(labels) and (labels.min() < 0 or labels.max() >= len(self.part_names)):
            raise MeshError(f"face labels must index part_names (0..{len(self.part_names) - 1})")

    # ---------------------------------------------------------------- queries
    def part_mask(self, part: str) -> np.ndarray:
        """(F,) bool: faces labelled ``part`` (all False for a part this instance lacks)."""
        if part not in self.part_names:
            raise KeyError(f"{self.category} has no part {part!r}; parts: {', '.join(self.part_names)}")
        return self.face_labels == self.part_names.index(part)

    def present_parts(self) -> tuple[str, ...]:
        """Parts with at least one face in this instance, in ``part_names`` order."""
        used = set(np.unique(self.face_labels).tolist())
        return tuple(n for i, n in enumerate(self.part_names) if i in used)

    def part_areas(self) -> dict[str, float]:
        """Surface area (m²) of each present part."""
        areas = np.bincount(self.face_labels, weights=self.mesh.area_faces,
                            minlength=len(self.part_names))
        return {n: float(a) for n, a in zip(self.part_names, areas) if a > 0}

    def sample_points(self, n: int, *, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """``n`` area-uniform surface points (n, 3) and their part indices (n,)."""
        pts, fidx = trimesh.sample.sample_surface(self.mesh, n, seed=seed)
        return np.asarray(pts), self.face_labels[fidx]

    # ---------------------------------------------------------------- files
    def sidecar(self) -> dict[str, Any]:
        return {
            "format": SIDECAR_FORMAT,
            "units": "m",
            "category": self.category,
            "seed": self.seed,
            "part_names": list(self.part_names),
            "num_faces": int(len(self.mesh.faces)),
            "face_labels": self.face_labels.astype(int).tolist(),
            "params": self.params,
        }

    def save(self, path: str | os.PathLike) -> Path:
        """Write the mesh to ``path`` (``.ply`` or ``.obj``) and labels to ``path``'s ``.json``.

        Returns the mesh path. Vertex and face order are kept exactly, so labels stay valid.
        """
        path = Path(path)
        if path.suffix.lower() not in LABELLED_MESH_SUFFIXES:
            raise MeshError(f"save a labelled mesh as one of {LABELLED_MESH_SUFFIXES}, not {path.suffix!r}")
        path.parent.mkdir(parents=True, exist_ok=True)
        kind = path.suffix.lower()[1:]
        if kind == "obj":
            data = trimesh.exchange.obj.export_obj(self.mesh, include_normals=False,
                                                   include_color=False, include_texture=False,
                                                   digits=10).encode()
        else:
            data = trimesh.exchange.ply.export_ply(self.mesh, encoding="binary")
        atomic_write_bytes(path, data, fsync=True)
        atomic_write_bytes(sidecar_path(path), json.dumps(self.sidecar(), indent=None).encode(), fsync=True)
        return path


def sidecar_path(mesh_path: str | os.PathLike) -> Path:
    """The sidecar JSON next to ``mesh_path`` (same stem, ``.json``)."""
    return Path(mesh_path).with_suffix(".json")


def load_labelled(path: str | os.PathLike) -> LabelledMesh:
    """Read a mesh written by :meth:`LabelledMesh.save` together with its sidecar JSON."""
    path = Path(path)
    side = sidecar_path(path)
    if not path.is_file():
        raise MeshError(f"no mesh file at {path}")
    if not side.is_file():
        raise MeshError(f"no label sidecar {side.name} next to {path}; "
                        "it is written by LabelledMesh.save")
    try:
        meta = json.loads(side.read_text())
    except json.JSONDecodeError as exc:
        raise MeshError(f"label sidecar {side} is not valid JSON: {exc}") from exc
    if meta.get("format") != SIDECAR_FORMAT:
        raise MeshError(f"{side} has format {meta.get('format')!r}; expected {SIDECAR_FORMAT!r}")
    mesh = trimesh.load(path, force="mesh", process=False, maintain_order=True)
    labels = np.asarray(meta["face_labels"], np.int64)
    if len(labels) != len(mesh.faces) or meta.get("num_faces") != len(mesh.faces):
        raise MeshError(f"{path.name} has {len(mesh.faces)} faces but its sidecar labels "
                        f"{len(labels)}; the files do not belong together")
    return LabelledMesh(mesh=mesh, face_labels=labels, part_names=tuple(meta["part_names"]),
                        category=meta["category"], seed=meta.get("seed"),
                        params=meta.get("params", {}))
