"""Grasp files (DESIGN.md §8): JSON, metres, right-handed, joints by name.

::

    {"hand": "shadowhand", "units": "m",
     "object": {"mesh": "mug.obj", "scale": 1.0},
     "task": "hold the mug by its handle",
     "grasps": [{"root": {"translation": [0, 0, 0], "quaternion_wxyz": [1, 0, 0, 0]},
                 "joints": {"FFJ4": 0.0, ...},
                 "metrics": {"penetration_mm": 1.2, "coverage": 0.35, "sim_success": true}}]}

The object mesh path is relative to the grasp file. Writes are atomic.
"""

from __future__ import annotations

import json
import math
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

    def object_path(self) -> Path | None:
        """Absolute path of the object mesh (resolved against the file's folder)."""
        if self.object_mesh is None:
            return None
        p = Path(self.object_mesh)
        if not p.is_absolute() and self.path is not None:
            p = self.path.parent / p
        return p

    def _where(self) -> str:
        return f"{self.path}: " if self.path else ""

    # ------------------------------------------------------------------ JSON
    def to_dict(self) -> dict:
        out = {"hand": self.hand, "units": FORMAT_UNITS}
        if self.object_mesh is not None:
            out["object"] = {"mesh": self.object_mesh, "scale": self.object_scale}
        if self.task is not None:
            out["task"] = self.task
        out.update(self.extra)
        out["grasps"] = [g.to_dict() for g in self.grasps]
        return out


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
    )


def load_grasp_file(path: str | Path) -> GraspSet:
    """Read and validate a grasp file."""
    path = Path(path)
    if not path.is_file():
        raise GraspFileError(f"grasp file {path} does not exist")
    try:
        raw = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise GraspFileError(f"{path}: not valid JSON ({exc})") from exc
    return parse_grasp_dict(raw, path)


def save_grasp_file(grasps: GraspSet, path: str | Path) -> Path:
    """Write a grasp file atomically; returns the path."""
    path = Path(path)
    atomic_write_text(path, json.dumps(grasps.to_dict(), indent=1) + "\n")
    grasps.path = path
    return path
