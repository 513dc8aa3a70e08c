"""What both dataset importers share: turning their hand poses into cmt grasps and writing files."""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import CmtError
from ..io import atomic_write_text
from .conventions import JointMap, map_joints, their_root_to_cmt_root

IMPORT_FORMAT = 1  #: version of the ``source`` entry the importers write


class ImportError_(CmtError):
    """A dataset file that cannot be imported (says which and why)."""


@dataclass
class ImportedGrasp:
    """One grasp, in cmt's conventions (object frame, metres)."""

    root: np.ndarray  #: (4, 4) cmt root pose in the object frame
    joints: dict[str, float]  #: cmt joint values by name
    source: dict  #: where it came from (file, index)
    extra_poses: dict[str, tuple[np.ndarray, dict[str, float]]] = field(default_factory=dict)
    clamped: dict[str, float] = field(default_factory=dict)  #: joint -> how far it was outside cmt's limits (rad)


@dataclass
class ImportReport:
    """What an import wrote."""

    files: list[Path] = field(default_factory=list)
    grasps: int = 0
    clamped_grasps: int = 0
    worst_clamp: float = 0.0  #: rad
    skipped: list[str] = field(default_factory=list)  #: one line per file or grasp left out

    def summary(self) -> dict:
        return {"files": [str(f) for f in self.files], "grasps": self.grasps, "clamped_grasps": self.clamped_grasps,
                "worst_clamp_rad": round(self.worst_clamp, 6), "skipped": self.skipped}


def euler_sxyz(rx: float, ry: float, rz: float) -> np.ndarray:
    """(3, 3) rotation of static-axis x, y, z Euler angles: Rz(rz) · Ry(ry) · Rx(rx)."""
    cx, sx, cy, sy, cz, sz = math.cos(rx), math.sin(rx), math.cos(ry), math.sin(ry), math.cos(rz), math.sin(rz)
    Rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    Ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    Rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def to_cmt(mapping: JointMap, hand, their_root: np.ndarray, their_joints: dict[str, float]) -> tuple[np.ndarray, dict[str, float], dict[str, float]]:
    """(cmt root pose, cmt joints clamped into cmt's limits, the clamps) of one of their poses."""
    root = their_root_to_cmt_root(mapping, their_root)
    joints = map_joints(mapping, their_joints)
    lo, hi = (hand.joint_limits[0].tolist(), hand.joint_limits[1].tolist())
    clamped = {}
    for n, a, b in zip(hand.joint_names, lo, hi):
        v = joints[n]
        c = min(max(v, a), b)
        if c != v:
            clamped[n] = abs(c - v)
            joints[n] = c
    return root, joints, clamped


def _root_dict(T: np.ndarray) -> dict:
    import torch

    from ..rotations import matrix_to_quaternion

    q = matrix_to_quaternion(torch.as_tensor(T[:3, :3], dtype=torch.float64)[None])[0]
    q = q / q.norm()
    return {"translation": [float(v) for v in T[:3, 3]], "quaternion_wxyz": [float(v) for v in q]}


def grasp_entry(g: ImportedGrasp) -> dict:
    """The grasp-file entry of one imported grasp (the grasp file format plus ``source`` and,
    where the dataset has them, ``poses``: other poses of the same grasp)."""
    out = {"root": _root_dict(g.root), "joints": {k: float(v) for k, v in g.joints.items()}, "metrics": {}, "source": g.source}
    if g.clamped:
        out["source"] = {**g.source, "clamped_rad": {k: round(v, 6) for k, v in g.clamped.items()}}
    if g.extra_poses:
        out["poses"] = {name: {"root": _root_dict(T), "joints": {k: float(v) for k, v in j.items()}}
                        for name, (T, j) in g.extra_poses.items()}
    return out


def mesh_entry(mesh: Path, out_file: Path, scale: float) -> dict:
    """The ``object`` entry: the mesh relative to the grasp file's folder (and absolute)."""
    absolute = os.path.abspath(mesh)
    rel = os.path.relpath(absolute, os.path.abspath(out_file.parent))
    return {"mesh": rel, "scale": float(scale), "mesh_absolute": absolute}


def write_grasp_file(path: Path, hand: str, mesh: Path, scale: float, grasps: list[ImportedGrasp], source: dict) -> Path:
    """One grasp file (atomic) of ``grasps`` on ``mesh`` at ``scale``."""
    doc = {
        "hand": hand,
        "units": "m",
        "object": mesh_entry(mesh, path, scale),
        "source": {"format": IMPORT_FORMAT, **source},
        "grasps": [grasp_entry(g) for g in grasps],
    }
    atomic_write_text(path, json.dumps(doc, indent=1) + "\n")
    return path


def scale_tag(scale: float) -> str:
    """``scale0.120``-style file name part (millimetre resolution of the scale factor)."""
    return f"scale{scale:.3f}"


def group_by_scale(values: list[float], tol: float = 1e-4) -> list[tuple[float, list[int]]]:
    """Indices grouped by equal scale (within ``tol``), in order of first appearance."""
    groups: list[tuple[float, list[int]]] = []
    for i, s in enumerate(values):
        for g in groups:
            if abs(g[0] - s) <= tol:
                g[1].append(i)
                break
        else:
            groups.append((s, [i]))
    return groups


def finite(x) -> bool:
    return bool(np.all(np.isfinite(np.asarray(x, dtype=np.float64))))
