"""The task region: where on the object a task lets the hand touch.

Object surface samples carry the semantic part of the face they lie on (a generated
instance's ``face_labels``, or a user's sidecar). A task names the parts it allows (a mug's
``handle``) and optionally an approach side; the synthesis energy then pulls contacts to the
nearest allowed sample and pushes every hand point away from the disallowed ones. A
task-free region (:meth:`TaskRegion.everywhere`) allows the whole surface.

Shapes: S region samples, metres, object frame.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
import torch
from torch import Tensor

from .errors import SynthesisError

#: approach sides by name, object frame (generated categories: z up, see their docs)
APPROACH_SIDES: dict[str, tuple[float, float, float]] = {
    "+x": (1, 0, 0), "-x": (-1, 0, 0), "+y": (0, 1, 0), "-y": (0, -1, 0), "+z": (0, 0, 1), "-z": (0, 0, -1),
    "top": (0, 0, 1), "above": (0, 0, 1), "bottom": (0, 0, -1), "below": (0, 0, -1),
    "front": (1, 0, 0), "back": (-1, 0, 0), "left": (0, 1, 0), "right": (0, -1, 0),
}


def approach_vector(approach) -> np.ndarray | None:
    """A unit (3,) vector from a task's approach (a side name, a 3-vector, or None).

    Names without a direction (``"side"``, ``"any"``, ``""``) give None: any side.
    """
    if approach is None:
        return None
    if isinstance(approach, str):
        key = approach.strip().lower()
        if key in ("", "any", "side", "sides", "around", "none"):
            return None
        if key not in APPROACH_SIDES:
            raise SynthesisError(f"unknown approach side {approach!r}; use one of {sorted(APPROACH_SIDES)} or a 3-vector")
        v = np.asarray(APPROACH_SIDES[key], dtype=np.float64)
    else:
        v = np.asarray(approach, dtype=np.float64).reshape(-1)
        if v.shape != (3,) or not np.isfinite(v).all() or np.linalg.norm(v) < 1e-9:
            raise SynthesisError(f"an approach direction must be a non-zero 3-vector, got {approach!r}")
    return v / np.linalg.norm(v)


@dataclass
class TaskRegion:
    """Labelled object surface samples and the parts a task allows."""

    points: Tensor  #: (S, 3) surface samples, metres
    normals: Tensor  #: (S, 3) outward unit normals
    labels: Tensor  #: (S,) int64 index into ``part_names`` (−1: unlabelled)
    part_names: tuple[str, ...]
    allowed_parts: tuple[str, ...]  #: the parts the task lets the hand touch
    allowed: Tensor  #: (S,) bool
    approach: Tensor | None = None  #: (3,) unit, from the object towards the hand

    @property
    def task_free(self) -> bool:
        return bool(self.allowed.all())

    @property
    def allowed_points(self) -> Tensor:
        return self.points[self.allowed]

    @property
    def allowed_normals(self) -> Tensor:
        return self.normals[self.allowed]

    @property
    def disallowed_points(self) -> Tensor:
        return self.points[~self.allowed]

    def to(self, device, dtype=None) -> "TaskRegion":
        kw = dict(device=device) if dtype is None else dict(device=device, dtype=dtype)
        return TaskRegion(
            self.points.to(**kw), self.normals.to(**kw), self.labels.to(device), self.part_names,
            self.allowed_parts, self.allowed.to(device), None if self.approach is None else self.approach.to(**kw),
        )

    def label_of(self, points: Tensor) -> Tensor:
        """(…, 3) object-frame points → (…,) label of the nearest region sample."""
        flat = points.reshape(-1, 3).to(self.points)
        idx = torch.cdist(flat, self.points).argmin(-1)
        return self.labels[idx].reshape(points.shape[:-1])

    def allowed_at(self, points: Tensor) -> Tensor:
        """(…, 3) → (…,) bool: is the nearest region sample on an allowed part."""
        flat = points.reshape(-1, 3).to(self.points)
        idx = torch.cdist(flat, self.points).argmin(-1)
        return self.allowed[idx].reshape(points.shape[:-1])

    # ------------------------------------------------------------------ constructors
    @classmethod
    def from_samples(
        cls,
        points,
        normals,
        labels,
        part_names: Sequence[str],
        parts: Sequence[str] | None,
        approach=None,
    ) -> "TaskRegion":
        """From labelled samples; ``parts=None`` allows everything (a task-free grasp)."""
        pts = torch.as_tensor(np.asarray(points), dtype=torch.float32)
        nrm = torch.as_tensor(np.asarray(normals), dtype=torch.float32)
        lab = torch.as_tensor(np.asarray(labels), dtype=torch.long)
        names = tuple(part_names)
        if parts is None:
            allowed = torch.ones(len(pts), dtype=torch.bool)
            parts = tuple(sorted({names[i] for i in lab.unique().tolist() if i >= 0}))
        else:
            parts = tuple(parts)
            if not parts:
                raise SynthesisError("a task must allow at least one part (or pass parts=None for task-free grasps)")
            unknown = [p for p in parts if p not in names]
            if unknown:
                raise SynthesisError(
                    f"the object has no part(s) {unknown}; its parts are {list(names)}. "
                    "Choose a task whose parts the object has."
                )
            ids = torch.tensor([names.index(p) for p in parts])
            allowed = (lab[:, None] == ids[None]).any(-1)
            if not bool(allowed.any()):
                raise SynthesisError(
                    f"no surface of the object is labelled {list(parts)} (the labels exist but no face "
                    "carries them); this instance lacks the task's parts"
                )
        vec = approach_vector(approach)
        return cls(pts, nrm, lab, names, parts, allowed, None if vec is None else torch.as_tensor(vec, dtype=torch.float32))

    @classmethod
    def from_labelled_mesh(cls, labelled, parts: Sequence[str] | None, approach=None, n: int = 4096, seed: int = 0) -> "TaskRegion":
        """From a :class:`~cmt_core.data.categories.labelled.LabelledMesh` (``mesh``,
        ``face_labels``, ``part_names``): ``n`` area-uniform samples labelled by their face."""
        import trimesh

        mesh = labelled.mesh
        pts, face = trimesh.sample.sample_surface(mesh, n, seed=seed)
        face = np.asarray(face)
        labels = np.asarray(labelled.face_labels)[face]
        normals = np.asarray(mesh.face_normals)[face]
        return cls.from_samples(pts, normals, labels, labelled.part_names, parts, approach)

    @classmethod
    def everywhere(cls, points, normals, approach=None) -> "TaskRegion":
        """Task-free: the whole surface is allowed."""
        pts = np.asarray(points)
        return cls.from_samples(pts, normals, np.zeros(len(pts), dtype=np.int64), ("surface",), None, approach)
