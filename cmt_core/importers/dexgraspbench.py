"""DexGraspBench grasps → cmt grasp files.

DexGraspBench (Chen et al. 2025) writes one ``.npy`` per grasp,
``graspdata/<object>/<scale_pose>/<i>.npy``: a pickled dict with

- ``grasp_qpos``, ``pregrasp_qpos``, ``squeeze_qpos``: the hand's root position (xyz,
  metres) and orientation (w x y z), then its 22 joints in the order of their MJCF
  (MuJoCo Menagerie's ShadowHand, ``tables/dexgraspbench_shadowhand.json``), all in the
  world frame of their scene;
- ``obj_pose`` (xyz, w x y z): the object's pose in that world; ``obj_scale``: the factor its
  mesh is scaled by; ``obj_path``: the object's folder, relative to their repository root.

The importer expresses the hand in the object's (scaled) frame, maps it onto cmt's hand,
and writes one grasp file per object and scale with the object's convex pieces
(``urdf/meshes/``, the pieces their MuJoCo scene loads; else ``mesh/coacd.obj``). The grasp
is ``grasp_qpos``; the pre-grasp and squeeze poses go with it under ``poses``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import CmtError
from .common import ImportedGrasp, ImportError_, ImportReport, finite, group_by_scale, scale_tag, to_cmt, write_grasp_file
from .conventions import load_mapping
from .mjcf import quat_matrix
from .safe_npy import UnsafePickleError, load_npy

DATASET = "dexgraspbench"
POSE_KEYS = ("grasp_qpos", "pregrasp_qpos", "squeeze_qpos")


def _pose(v) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = quat_matrix(v[3:7])
    T[:3, 3] = v[:3]
    return T


def object_pieces(obj_dir: Path) -> Path:
    """The object's convex pieces: ``urdf/meshes/`` (a folder of hulls) or ``mesh/coacd.obj``."""
    folder = obj_dir / "urdf" / "meshes"
    if folder.is_dir() and any(folder.glob("*.obj")):
        return folder
    single = obj_dir / "mesh" / "coacd.obj"
    if single.is_file():
        return single
    raise ImportError_(f"the object folder {obj_dir} has neither urdf/meshes/*.obj nor mesh/coacd.obj")


def find_files(path: Path) -> list[Path]:
    if path.is_file():
        return [path]
    if path.is_dir():
        return sorted(path.rglob("*.npy"), key=lambda p: (str(p.parent), _num(p.stem)))
    raise ImportError_(f"{path} does not exist")


def _num(stem: str):
    return (0, int(stem)) if stem.isdigit() else (1, stem)


def import_dexgraspbench(path: str | Path, root: str | Path, out_dir: str | Path, hand=None) -> ImportReport:
    """Import one DexGraspBench ``.npy`` or a folder of them (searched recursively)."""
    path, root = Path(path), Path(root)
    files = find_files(path)
    if not files:
        raise ImportError_(f"no .npy files under {path}")
    if not root.is_dir():
        raise ImportError_(f"--root {root} is not a folder (it is the folder their obj_path is relative to)")
    if hand is None:
        import torch

        from ..plugins import build_registry

        hand = build_registry().load_hand("shadowhand", dtype=torch.float64)
    mapping = load_mapping(DATASET, hand.name)
    order = mapping.source_order
    report = ImportReport()
    by_object: dict[str, list[tuple[float, ImportedGrasp]]] = {}
    for f in files:
        try:
            entry = load_npy(f)
        except UnsafePickleError:
            raise  # a file that would run code stops the whole import
        except CmtError as exc:  # one unreadable file is reported, the rest import
            report.skipped.append(str(exc))
            continue
        why = _check_entry(entry, len(order))
        if why:
            report.skipped.append(f"{f}: {why}")
            continue
        T_obj = _pose(np.asarray(entry["obj_pose"], dtype=np.float64))
        inv = np.linalg.inv(T_obj)
        poses = {}
        clamped_all = {}
        for key in POSE_KEYS:
            if key not in entry:
                continue
            v = np.asarray(entry[key], dtype=np.float64)
            their_root = inv @ _pose(v)
            joints = dict(zip(order, v[7:].tolist()))
            cmt_root, cmt_joints, clamped = to_cmt(mapping, hand, their_root, joints)
            poses[key] = (cmt_root, cmt_joints)
            if key == "grasp_qpos":
                clamped_all = clamped
        root_T, joints = poses.pop("grasp_qpos")
        extra = {k.replace("_qpos", ""): v for k, v in poses.items()}
        g = ImportedGrasp(root_T, joints, {"file": str(f), "index": 0}, extra_poses=extra, clamped=clamped_all)
        by_object.setdefault(str(entry["obj_path"]), []).append((float(entry["obj_scale"]), g))
    if not by_object:
        raise ImportError_(f"no grasp could be read ({report.skipped[0] if report.skipped else 'no files'})")
    found = {}
    for obj_path, items in by_object.items():
        obj_dir = root / obj_path
        if not obj_dir.is_dir():
            report.skipped.append(f"{len(items)} grasps: object folder {obj_dir} does not exist (check --root)")
            continue
        found[obj_path] = object_pieces(obj_dir)
    if not found:
        raise ImportError_(report.skipped[-1])
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    for obj_path, pieces in found.items():
        items = by_object[obj_path]
        for scale, idx in group_by_scale([s for s, _ in items]):
            chosen = [items[i][1] for i in idx]
            out = out_dir / f"{Path(obj_path).name}_{scale_tag(scale)}.json"
            write_grasp_file(out, hand.name, pieces, scale, chosen, {
                "dataset": DATASET, "object": obj_path, "root": str(root), "mapping": f"{DATASET}_{hand.name}",
                "their_model": mapping.model, "scale": scale, "grasp": "grasp_qpos",
                "poses": "pregrasp_qpos and squeeze_qpos under each grasp's 'poses'",
            })
            report.files.append(out)
            report.grasps += len(chosen)
            report.clamped_grasps += sum(1 for g in chosen if g.clamped)
            report.worst_clamp = max([report.worst_clamp, *(max(g.clamped.values()) for g in chosen if g.clamped)])
    return report


def _check_entry(entry, joints: int) -> str | None:
    if not isinstance(entry, dict):
        return f"not a DexGraspBench grasp (a dict), got {type(entry).__name__}"
    missing = [k for k in ("grasp_qpos", "obj_pose", "obj_scale", "obj_path") if k not in entry]
    if missing:
        return f"lacks {', '.join(missing)}"
    for key in POSE_KEYS:
        if key in entry:
            v = np.asarray(entry[key])
            if v.shape != (7 + joints,):
                return f"{key} has shape {v.shape}, expected ({7 + joints},) (xyz, wxyz, {joints} joints)"
            if not finite(v) or abs(np.linalg.norm(v[3:7]) - 1) > 1e-2:
                return f"{key} has NaN values or a quaternion that is not unit"
    pose = np.asarray(entry["obj_pose"])
    if pose.shape != (7,) or not finite(pose):
        return "obj_pose is not 7 finite numbers (xyz, wxyz)"
    try:
        scale = float(entry["obj_scale"])
    except (TypeError, ValueError):
        return "obj_scale is not a number"
    if not (np.isfinite(scale) and scale > 0):
        return "obj_scale is not positive"
    if not isinstance(entry["obj_path"], str):
        return "obj_path is not a string"
    return None
