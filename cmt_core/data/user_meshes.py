"""User meshes as category instances: ``FOLDER/<category>/<name>.<ext>`` (+ optional labels).

A folder of meshes becomes instances of categories by path: ``mugs/a.obj`` and
``mugs/b.stl`` are two instances of ``mugs``; the category is the first folder below the
root, normalised (lower case, ``-``/space → ``_``, a leading catalogue number such as YCB's
``025_`` or ``065-a_`` dropped: ``ycb/025_mug/nontextured.stl`` → category ``mug`` when the
root is ``ycb``). Deeper folders are part of the instance name.

**Part labels (optional).** A sidecar JSON next to the mesh (same stem, ``.json``; for a
mesh named ``nontextured.stl`` also ``labels.json`` in its folder) gives semantic parts per
face, in one of two forms:

- the sidecar :meth:`~cmt_core.data.categories.labelled.LabelledMesh.save` writes
  (``format: "cmt-labelled-mesh/1"``, ``part_names``, ``face_labels``);
- a hand-written ``{"part_names": [...], "face_labels": [...]}`` or
  ``{"parts": {"handle": [face ids], ...}}`` (unlisted faces get the part ``"other"``).

Either may add ``"category"`` (overrides the folder) and ``"tasks"``: a list of
``{"name", "parts", "texts", "approach"}`` objects. Face ids index the faces of the file as
trimesh loads it with ``process=False`` (the file's own order).

**Tasks.** A labelled instance gets the tasks of its sidecar, else the built-in tasks of
its category (:func:`cmt_core.data.tasks.tasks_for`) whose parts it has. Without labels, or
when no task applies, its grasps are task-free (the whole surface may be touched).

Units: metres. A mesh whose extent suggests millimetres is refused with
:class:`~cmt_core.errors.MeshError` (from :class:`~cmt_core.objects.cloud.ObjectCloud`),
naming the scale to pass.
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

from ..errors import MeshError
from ..objects.cloud import MAX_EXTENT_M, MESH_SUFFIXES
from ..objects.readers import empty_geometry_error
from .tasks import Task

LABEL_FORMAT = "cmt-labelled-mesh/1"
OTHER_PART = "other"


def normalize_category(name: str) -> str:
    """``"025_mug"`` → ``"mug"``, ``"065-a_cups"`` → ``"cups"``, ``"Coffee Mugs"`` → ``"coffee_mugs"``."""
    key = str(name).strip().lower()
    key = re.sub(r"^\d+(-[a-z])?[_\-\s]+", "", key)
    return re.sub(r"[\s\-_]+", "_", key).strip("_") or str(name).strip().lower()


def _slug(text: str) -> str:
    return re.sub(r"[^a-z0-9]+", "_", text.lower()).strip("_") or "mesh"


@dataclass
class UserObject:
    """One user mesh: where it is, its category and (optionally) its labels and tasks."""

    path: Path  #: the mesh file
    category: str
    name: str  #: instance name, unique within the category
    scale: float = 1.0
    part_names: tuple[str, ...] | None = None
    face_labels: np.ndarray | None = None  #: (F,) int64 indices into part_names
    tasks: list[Task] = field(default_factory=list)  #: empty: task-free grasps
    labels_path: Path | None = None

    @property
    def labelled(self) -> bool:
        return self.face_labels is not None

    @property
    def object_id(self) -> str:
        return f"{self.category}/{self.name}"

    def load_mesh(self):
        """The mesh (trimesh, file order kept), scaled to metres; units checked."""
        import trimesh

        try:
            mesh = trimesh.load(str(self.path), force="mesh", process=False, maintain_order=True)
        except Exception as exc:
            raise MeshError(f"{self.path}: could not be read ({exc})") from exc
        if len(mesh.faces) == 0:
            if len(mesh.vertices) == 0:
                raise empty_geometry_error(self.path, f"mesh {str(self.path)!r}")
            raise MeshError(f"{self.path}: no triangles")
        if self.scale != 1.0:
            mesh.apply_scale(self.scale)
        extent = float(np.max(mesh.extents))
        if extent > MAX_EXTENT_M:
            raise MeshError(
                f"{self.path} is {extent:.3g} units across; cmt works in metres and a hand-held object is "
                f"at most {MAX_EXTENT_M:g} m. If the file is in millimetres pass --scale 0.001, "
                f"giving {extent * 0.001:.3g} m."
            )
        if self.face_labels is not None and len(self.face_labels) != len(mesh.faces):
            raise MeshError(
                f"{self.labels_path}: labels {len(self.face_labels)} faces but {self.path.name} has "
                f"{len(mesh.faces)}; the label file does not belong to this mesh"
            )
        return mesh

    def labelled_mesh(self):
        """A :class:`~cmt_core.data.categories.labelled.LabelledMesh` (all faces ``"surface"``
        when the object has no labels)."""
        from .categories.labelled import LabelledMesh

        mesh = self.load_mesh()
        if self.face_labels is None:
            return LabelledMesh(mesh, np.zeros(len(mesh.faces), np.int64), ("surface",), self.category, None,
                                {"source": str(self.path), "labels": "none"})
        return LabelledMesh(mesh, self.face_labels, self.part_names, self.category, None,
                            {"source": str(self.path), "labels": str(self.labels_path)})


def _sidecar_for(mesh_path: Path) -> Path | None:
    for cand in (mesh_path.with_suffix(".json"), mesh_path.parent / "labels.json"):
        if cand.is_file() and cand != mesh_path:
            return cand
    return None


def _parse_labels(raw: dict, where: Path) -> tuple[tuple[str, ...], np.ndarray]:
    if "face_labels" in raw:
        names = raw.get("part_names")
        if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
            raise MeshError(f"{where}: 'part_names' must be a non-empty list of part names")
        labels = np.asarray(raw["face_labels"], dtype=np.int64)
        if labels.ndim != 1 or (labels.size and (labels.min() < 0 or labels.max() >= len(names))):
            raise MeshError(f"{where}: 'face_labels' must be a list of indices into part_names (0..{len(names) - 1})")
        return tuple(names), labels
    if "parts" in raw and isinstance(raw["parts"], dict):
        names = list(raw["parts"])
        if OTHER_PART not in names:
            names.append(OTHER_PART)
        faces = {k: np.asarray(v, dtype=np.int64) for k, v in raw["parts"].items()}
        n = int(raw.get("num_faces", 1 + max((int(v.max()) for v in faces.values() if v.size), default=-1)))
        labels = np.full(n, names.index(OTHER_PART), dtype=np.int64)
        for k, v in faces.items():
            if v.size and (v.min() < 0 or v.max() >= n):
                raise MeshError(f"{where}: part {k!r} lists face ids outside 0..{n - 1}")
            labels[v] = names.index(k)
        return tuple(names), labels
    raise MeshError(f"{where}: a label file needs 'part_names' + 'face_labels', or 'parts'")


def _sidecar_tasks(raw: dict, category: str, part_names: Sequence[str], where: Path) -> list[Task]:
    out = []
    for i, t in enumerate(raw.get("tasks", [])):
        try:
            name = str(t.get("name") or f"task_{i}")
            parts = tuple(t["parts"])
            texts = tuple(t.get("texts") or [f"grasp the {category.replace('_', ' ')} by the {' and '.join(parts)}"])
            approach = t.get("approach")
        except (KeyError, TypeError, AttributeError) as exc:
            raise MeshError(f"{where}: task #{i} needs 'parts' (and optionally 'name', 'texts', 'approach')") from exc
        missing = [p for p in parts if p not in part_names]
        if missing:
            raise MeshError(f"{where}: task {name!r} names parts {missing} that the labels do not have ({list(part_names)})")
        out.append(Task(category, name, parts, approach, texts))
    return out


def load_user_object(path: str | Path, *, root: str | Path | None = None, category: str | None = None,
                     scale: float = 1.0) -> UserObject:
    """Describe one user mesh (reads its label sidecar; the mesh itself is read lazily)."""
    from .categories.spec import normalize_name
    from .tasks import tasks_for

    path = Path(path)
    if not path.is_file():
        raise MeshError(f"mesh file {path} does not exist")
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise MeshError(f"{path}: unsupported mesh type {path.suffix!r}; use one of {', '.join(MESH_SUFFIXES)}")
    if root is not None:
        rel = Path(os.path.abspath(path)).relative_to(os.path.abspath(root))  # symlinks kept as laid out
        folder = rel.parts[0] if len(rel.parts) > 1 else path.parent.name
        rest = [*rel.parts[1:-1], path.stem] if len(rel.parts) > 1 else [path.stem]
    else:
        folder, rest = path.parent.name, [path.stem]
    side = _sidecar_for(path)
    raw = {}
    part_names = labels = None
    if side is not None:
        try:
            raw = json.loads(side.read_text())
        except json.JSONDecodeError as exc:
            raise MeshError(f"{side}: not valid JSON ({exc})") from exc
        if not isinstance(raw, dict):
            raise MeshError(f"{side}: a label file is a JSON object")
        part_names, labels = _parse_labels(raw, side)
    cat = normalize_category(category or raw.get("category") or folder)
    # the folder is part of the name when it is not the category verbatim ("025_mug"), so
    # that YCB's 065-a_cups and 065-d_cups stay two instances of "cups"
    if folder != cat:
        rest = [folder, *rest]
    name = _slug("_".join(rest))
    obj = UserObject(path, cat, name, float(scale), part_names, labels, labels_path=side)
    if part_names is not None:
        obj.tasks = _sidecar_tasks(raw, cat, part_names, side)
        if not obj.tasks:
            try:
                builtin = tasks_for(normalize_name(cat))
            except KeyError:  # UnknownCategoryError: a category cmt has no tasks for
                builtin = []
            present = {part_names[i] for i in np.unique(labels).tolist()}
            obj.tasks = [t for t in builtin if t.applies_to(present)]
    return obj


def scan_user_meshes(root: str | Path, *, scale: float = 1.0) -> list[UserObject]:
    """Every mesh under ``root`` (recursive, sorted by path) as a :class:`UserObject`.

    Raises :class:`MeshError` when the folder holds no mesh, or when two files would be the
    same instance of one category.
    """
    root = Path(root)
    if not root.is_dir():
        raise MeshError(f"mesh folder {root} does not exist")
    files = sorted(p for p in root.rglob("*") if p.is_file() and p.suffix.lower() in MESH_SUFFIXES)
    if not files:
        raise MeshError(f"no meshes ({', '.join(MESH_SUFFIXES)}) under {root}; lay them out as {root}/<category>/<name>.obj")
    out, seen = [], {}
    for f in files:
        obj = load_user_object(f, root=root, scale=scale)
        if obj.object_id in seen:
            raise MeshError(f"{f} and {seen[obj.object_id]} are both instance {obj.object_id!r}; rename one")
        seen[obj.object_id] = f
        out.append(obj)
    return out


def group_by_category(objects: Sequence[UserObject]) -> dict[str, list[UserObject]]:
    """Category → its instances (sorted by name; the first is the category's template)."""
    groups: dict[str, list[UserObject]] = {}
    for o in objects:
        groups.setdefault(o.category, []).append(o)
    return {k: sorted(v, key=lambda o: o.name) for k, v in sorted(groups.items())}
