"""DexGraspNet grasps → cmt grasp files.

DexGraspNet (Wang et al., ICRA 2023) releases its ShadowHand grasps as one file per object,
``dataset/<object code>.npy``: a pickled list of dicts, each with

- ``qpos``: the hand's joint values by their MJCF joint names (``robot0:FFJ3`` …, see
  ``tables/dexgraspnet_shadowhand.json`` for what each one is in cmt), the root translation
  ``WRJTx``, ``WRJTy``, ``WRJTz`` (metres) and rotation ``WRJRx``, ``WRJRy``, ``WRJRz``
  (static-axis x-y-z Euler angles, R = Rz · Ry · Rx), the pose of their hand model's root
  body (the palm) in the object frame;
- ``scale``: the factor the object's mesh was scaled by for that grasp (the pose is in the
  scaled object's frame).

The object's convex pieces are ``meshdata/<object code>/coacd/decomposed.obj``. The importer
writes one cmt grasp file per scale, naming those pieces at that scale, so that
``cmt evaluate`` simulates exactly the pieces DexGraspNet validated with.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .common import ImportedGrasp, ImportError_, ImportReport, euler_sxyz, finite, group_by_scale, scale_tag, to_cmt, write_grasp_file
from .conventions import load_mapping
from .safe_npy import load_npy

DATASET = "dexgraspnet"
ROOT_KEYS = ("WRJTx", "WRJTy", "WRJTz", "WRJRx", "WRJRy", "WRJRz")


def default_meshdata(npy: Path) -> Path:
    """``../meshdata`` beside the file's folder (DexGraspNet's ``data/dataset`` and ``data/meshdata``)."""
    return npy.resolve().parent.parent / "meshdata"


def their_root_pose(qpos: dict) -> np.ndarray:
    """(4, 4) pose of their hand root (the palm body) from ``WRJT*`` and ``WRJR*``."""
    T = np.eye(4)
    T[:3, :3] = euler_sxyz(float(qpos["WRJRx"]), float(qpos["WRJRy"]), float(qpos["WRJRz"]))
    T[:3, 3] = [float(qpos["WRJTx"]), float(qpos["WRJTy"]), float(qpos["WRJTz"])]
    return T


def import_dexgraspnet(npy: str | Path, out_dir: str | Path, meshdata: str | Path | None = None, hand=None) -> ImportReport:
    """Import one DexGraspNet object file; one grasp file per object scale in ``out_dir``."""
    npy = Path(npy)
    if not npy.is_file():
        raise ImportError_(f"DexGraspNet file {npy} does not exist")
    code = npy.stem
    meshdata = Path(meshdata) if meshdata is not None else default_meshdata(npy)
    mesh = meshdata / code / "coacd" / "decomposed.obj"
    if not mesh.is_file():
        raise ImportError_(f"the object's convex pieces {mesh} do not exist; pass --meshdata DIR (the folder holding {code}/coacd/)")
    data = load_npy(npy)
    if isinstance(data, dict):
        data = [data]
    if not isinstance(data, list) or not data:
        raise ImportError_(f"{npy}: expected a list of grasps (dicts with 'qpos' and 'scale'), got {type(data).__name__}")
    if hand is None:
        import torch

        from ..plugins import build_registry

        hand = build_registry().load_hand("shadowhand", dtype=torch.float64)
    mapping = load_mapping(DATASET, hand.name)
    report = ImportReport()
    grasps: list[ImportedGrasp] = []
    scales: list[float] = []
    needed = [r["source"] for r in mapping.joints.values() if "source" in r]
    for i, entry in enumerate(data):
        why = _check_entry(entry, needed)
        if why:
            report.skipped.append(f"{npy.name} #{i}: {why}")
            continue
        qpos = entry["qpos"]
        root, joints, clamped = to_cmt(mapping, hand, their_root_pose(qpos), {k: float(qpos[k]) for k in needed})
        grasps.append(ImportedGrasp(root, joints, {"file": str(npy), "index": i}, clamped=clamped))
        scales.append(float(entry["scale"]))
    if not grasps:
        raise ImportError_(f"{npy}: no grasp could be read ({report.skipped[0] if report.skipped else 'empty'})")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    for scale, idx in group_by_scale(scales):
        chosen = [grasps[i] for i in idx]
        # the pose is in the scaled object's frame: the mesh is scaled, the grasp is not
        path = out_dir / f"{code}_{scale_tag(scale)}.json"
        write_grasp_file(path, hand.name, mesh, scale, chosen, {
            "dataset": DATASET, "file": str(npy), "object": code, "mapping": f"{DATASET}_{hand.name}",
            "their_model": mapping.model, "scale": scale,
        })
        report.files.append(path)
        report.grasps += len(chosen)
        report.clamped_grasps += sum(1 for g in chosen if g.clamped)
        report.worst_clamp = max([report.worst_clamp, *(max(g.clamped.values()) for g in chosen if g.clamped)])
    return report


def _check_entry(entry, needed: list[str]) -> str | None:
    if not isinstance(entry, dict) or not isinstance(entry.get("qpos"), dict):
        return "not a dict with a 'qpos' dict"
    qpos = entry["qpos"]
    missing = [k for k in (*ROOT_KEYS, *needed) if k not in qpos]
    if missing:
        return f"qpos lacks {', '.join(missing[:4])}{' …' if len(missing) > 4 else ''}"
    try:
        values = [float(qpos[k]) for k in (*ROOT_KEYS, *needed)]
        scale = float(entry.get("scale", "nan"))
    except (TypeError, ValueError):
        return "a value is not a number"
    if not finite(values):
        return "NaN or infinite values"
    if not (np.isfinite(scale) and scale > 0):
        return f"scale {entry.get('scale')!r} is not a positive number"
    return None
