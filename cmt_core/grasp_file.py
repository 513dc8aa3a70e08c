"""Grasp files: JSON, metres, right-handed, joints by name (docs/grasp_file.md).

::

    {"hand": "shadowhand", "units": "m",
     "object": {"mesh": "mug.obj", "scale": 1.0, "mesh_given": "data/mug.obj",
                "mesh_absolute": "/home/me/data/mug.obj", "mesh_sha256": "9f2c..."},
     "task": "hold the mug by its handle",
     "grasps": [{"root": {"translation": [0, 0, 0], "quaternion_wxyz": [1, 0, 0, 0]},
                 "joints": {"FFJ4": 0.0, ...},
                 "metrics": {"penetration_mm": 1.2, "coverage": 0.35, "sim_success": true}}]}

``object.mesh`` is relative to the grasp file's folder; ``mesh_given`` is the path as the
user gave it, ``mesh_absolute`` its absolute form (symbolic links kept) and ``mesh_sha256``
its content hash. A file that moved finds its mesh by the relative path, the absolute one,
then next to itself; files with only ``mesh`` and ``scale`` still load. Writes are atomic.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from torch import Tensor

from .errors import GraspFileError
from .io import atomic_write_text, file_mode  # noqa: F401  (also importable from here)
from .rotations import matrix_to_quaternion, quaternion_to_matrix

FORMAT_UNITS = "m"


@dataclass
class Grasp:
    """One grasp: root pose in the object frame plus joint values by name."""

    translation: tuple[float, float, float]
    quaternion_wxyz: tuple[float, float, float, float]
    joints: dict[str, float]
    metrics: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {
            "root": {"translation": list(self.translation), "quaternion_wxyz": list(self.quaternion_wxyz)},
            "joints": dict(self.joints),
            "metrics": dict(self.metrics),
        }


@dataclass
class GraspSet:
    """The contents of one grasp file."""

    hand: str
    grasps: list[Grasp]
    object_mesh: str | None = None
    object_scale: float = 1.0
    task: str | None = None
    extra: dict[str, Any] = field(default_factory=dict)
    path: Path | None = None
    #: more about the mesh: ``mesh_given``, ``mesh_absolute``, ``mesh_sha256`` (see :func:`mesh_reference`)
    object_info: dict[str, Any] = field(default_factory=dict)

    # ------------------------------------------------------------------ conversion
    @classmethod
    def from_poses(
        cls,
        hand,
        poses: Tensor,
        *,
        object_mesh: str | None = None,
        object_scale: float = 1.0,
        task: str | None = None,
        metrics: list[dict] | None = None,
    ) -> "GraspSet":
        """Build from (B, 9 + D) poses of ``hand`` (a :class:`~cmt_core.hands.model.HandModel`)."""
        poses = poses.detach().cpu().double()
        t, r, q = hand.split_pose(poses)
        quat = matrix_to_quaternion(r)
        grasps = []
        for i in range(poses.shape[0]):
            grasps.append(
                Grasp(
                    tuple(t[i].tolist()),
                    tuple(quat[i].tolist()),
                    hand.joints_to_dict(q[i]),
                    dict(metrics[i]) if metrics else {},
                )
            )
        return cls(hand.name, grasps, object_mesh, object_scale, task)

    def poses(self, hand, *, check_limits: bool = True) -> Tensor:
        """(B, 9 + D) poses for ``hand``; raises :class:`GraspFileError` on any mismatch."""
        if hand.name != self.hand:
            raise GraspFileError(
                f"{self._where()}grasps are for hand {self.hand!r}, not {hand.name!r}; "
                "recover them for another hand with `cmt maps` then `cmt recover --hand ...`"
            )
        if not self.grasps:
            return torch.zeros(0, hand.pose_dim, dtype=hand.dtype, device=hand.device)
        trans = torch.tensor([g.translation for g in self.grasps], dtype=hand.dtype)
        quat = torch.tensor([g.quaternion_wxyz for g in self.grasps], dtype=hand.dtype)
        joints = []
        for i, g in enumerate(self.grasps):
            try:
                joints.append(hand.joints_from_dict(g.joints, check_limits=check_limits))
            except GraspFileError as exc:
                raise type(exc)(f"{self._where()}grasp #{i}: {exc}") from exc
        rot = quaternion_to_matrix(quat)
        return hand.make_pose(trans.to(hand.device), rot.to(hand.device), torch.stack(joints))

    def set_object(self, mesh: str | os.PathLike, grasp_file: str | os.PathLike, scale: float | None = None) -> None:
        """Name ``mesh`` (a path as the user gave it) as the object, for a file saved at ``grasp_file``."""
        info = mesh_reference(mesh, grasp_file)
        self.object_mesh = info.pop("mesh")
        self.object_info = info
        if scale is not None:
            self.object_scale = float(scale)

    def object_candidates(self) -> list[Path]:
        """Where the object mesh may be, in the order tried: the recorded path (relative to
        the file's folder), its absolute form when it was recorded, the same name next to the file."""
        if self.object_mesh is None:
            return []
        p = Path(self.object_mesh)
        out = [p if p.is_absolute() or self.path is None else self.path.parent / p]
        if self.object_info.get("mesh_absolute"):
            out.append(Path(self.object_info["mesh_absolute"]))
        if self.path is not None:
            out.append(self.path.parent / p.name)
        unique: list[Path] = []
        for c in out:
            if c not in unique:
                unique.append(c)
        return unique

    def object_path(self) -> Path | None:
        """Path of the object mesh: the first of :meth:`object_candidates` that exists (else
        the first, for the caller to report); ``None`` when the file names no mesh. A mesh found
        by a fallback whose content differs from the recorded hash gives a warning."""
        candidates = self.object_candidates()
        if not candidates:
            return None
        for i, c in enumerate(candidates):
            if c.exists():
                want = self.object_info.get("mesh_sha256")
                if i > 0 and want and c.is_file() and file_sha256(c) != want:
                    warnings.warn(f"{self._where()}the object mesh found at {c} differs from the one the file was "
                                  f"written with (content hash); using it anyway", stacklevel=2)
                return c
        return candidates[0]

    def require_object_path(self) -> Path:
        """:meth:`object_path`, or :class:`GraspFileError` naming every path tried."""
        path = self.object_path()
        if path is None:
            raise GraspFileError(f"{self._where()}the grasp file names no object mesh ('object': {{'mesh': ...}}); "
                                 "pass the object (--object MESH)")
        if not path.exists():
            tried = ", ".join(str(c) for c in self.object_candidates())
            raise GraspFileError(f"{self._where()}its object mesh {self.object_mesh!r} is not at {tried}; put the mesh "
                                 "next to the grasp file or pass it (--object MESH)")
        return path

    def _where(self) -> str:
        return f"{self.path}: " if self.path else ""

    # ------------------------------------------------------------------ JSON
    def to_dict(self) -> dict:
        out = {"hand": self.hand, "units": FORMAT_UNITS}
        if self.object_mesh is not None:
            out["object"] = {"mesh": self.object_mesh, "scale": self.object_scale, **self.object_info}
        if self.task is not None:
            out["task"] = self.task
        out.update(self.extra)
        out["grasps"] = [g.to_dict() for g in self.grasps]
        return out


def file_sha256(path: str | os.PathLike) -> str:
    """SHA-256 of a file's bytes; of a folder (convex pieces), over its files' names and bytes."""
    h = hashlib.sha256()
    path = Path(path)
    files = sorted(f for f in path.iterdir() if f.is_file()) if path.is_dir() else [path]
    for f in files:
        if path.is_dir():
            h.update(f.name.encode() + b"\0")
        with open(f, "rb") as fh:
            for chunk in iter(lambda: fh.read(1 << 20), b""):
                h.update(chunk)
    return h.hexdigest()


def mesh_reference(mesh: str | os.PathLike, grasp_file: str | os.PathLike) -> dict[str, str]:
    """The ``object`` entries naming ``mesh`` in a grasp file written at ``grasp_file``:
    ``mesh`` relative to the file's folder, ``mesh_given`` as passed, ``mesh_absolute``
    (symbolic links kept, so a link and its target stay what the user named) and, when the
    mesh exists, ``mesh_sha256``."""
    given = os.fspath(mesh)
    absolute = os.path.abspath(given)
    folder = os.path.abspath(os.path.dirname(os.fspath(grasp_file)) or ".")
    try:
        rel = os.path.relpath(absolute, folder)
    except ValueError:  # another drive (Windows)
        rel = absolute
    info = {"mesh": rel, "mesh_given": given, "mesh_absolute": absolute}
    if os.path.exists(absolute):
        info["mesh_sha256"] = file_sha256(absolute)
    return info


def _fail(path, msg) -> GraspFileError:
    return GraspFileError(f"{path}: {msg}")


def _vector(path, i, key, value, n) -> tuple[float, ...]:
    if not isinstance(value, (list, tuple)) or len(value) != n:
        raise _fail(path, f"grasp #{i}: {key} must be a list of {n} numbers, got {value!r}")
    out = tuple(float(v) for v in value)
    if not all(math.isfinite(v) for v in out):
        raise _fail(path, f"grasp #{i}: {key} contains NaN or infinity")
    return out


def parse_grasp_dict(raw: Any, path: str | Path = "<dict>") -> GraspSet:
    """Validate a decoded grasp file."""
    if not isinstance(raw, dict):
        raise _fail(path, "a grasp file is a JSON object")
    for key in ("hand", "grasps"):
        if key not in raw:
            raise _fail(path, f"missing required key {key!r}")
    units = raw.get("units", FORMAT_UNITS)
    if units != FORMAT_UNITS:
        raise _fail(path, f"units must be 'm' (metres), got {units!r}; convert the file to metres")
    obj = raw.get("object") or {}
    if not isinstance(obj, dict):
        raise _fail(path, "'object' must be an object with 'mesh' and 'scale'")
    if not isinstance(raw["grasps"], list):
        raise _fail(path, "'grasps' must be a list")
    grasps = []
    for i, g in enumerate(raw["grasps"]):
        if not isinstance(g, dict) or "root" not in g or "joints" not in g:
            raise _fail(path, f"grasp #{i} needs 'root' and 'joints'")
        root = g["root"]
        t = _vector(path, i, "root.translation", root.get("translation"), 3)
        q = _vector(path, i, "root.quaternion_wxyz", root.get("quaternion_wxyz"), 4)
        if abs(math.sqrt(sum(v * v for v in q)) - 1) > 1e-3:
            raise _fail(path, f"grasp #{i}: quaternion_wxyz must have unit norm, got {q}")
        if not isinstance(g["joints"], dict):
            raise _fail(path, f"grasp #{i}: 'joints' must map joint names to values")
        try:
            joints = {str(k): float(v) for k, v in g["joints"].items()}
        except (TypeError, ValueError) as exc:
            raise _fail(path, f"grasp #{i}: joint values must be numbers ({exc})") from exc
        grasps.append(Grasp(t, q, joints, dict(g.get("metrics", {}))))
    known = {"hand", "units", "object", "task", "grasps"}
    return GraspSet(
        hand=str(raw["hand"]),
        grasps=grasps,
        object_mesh=obj.get("mesh"),
        object_scale=float(obj.get("scale", 1.0)),
        task=raw.get("task"),
        extra={k: v for k, v in raw.items() if k not in known},
        path=Path(path) if not isinstance(path, Path) else path,
        object_info={k: v for k, v in obj.items() if k not in ("mesh", "scale")},
    )


def load_grasp_file(path: str | Path) -> GraspSet:
    """Read and validate a grasp file."""
    from .file_kinds import detect_kind, wrong_kind_message

    path = Path(path)
    if not path.is_file():
        raise GraspFileError(f"grasp file {path} does not exist" if not path.exists() else f"{path} is a folder, not a grasp file")
    kind = detect_kind(path)
    if kind not in ("grasp file", "unknown"):
        raise GraspFileError(wrong_kind_message(path, kind, "grasp file"))
    try:
        raw = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise GraspFileError(f"{path}: not a grasp file (not valid JSON: {exc})") from exc
    return parse_grasp_dict(raw, path)


def save_grasp_file(grasps: GraspSet, path: str | Path) -> Path:
    """Write a grasp file atomically; returns the path."""
    path = Path(path)
    atomic_write_text(path, json.dumps(grasps.to_dict(), indent=1) + "\n")
    grasps.path = path
    return path
