"""Maps files (``.npz``): what ``cmt maps`` writes and ``cmt recover`` reads (docs/maps_file.md).

Keys: ``points`` (N, 3), ``normals`` (N, 3), ``contact`` (B, N) and optionally ``part``
(B, N) int64 and ``direction`` (B, N, 3); plus ``hand`` and ``object`` (strings) when known.
A user's own predicted maps need only ``points``, ``normals`` (or an object mesh to take
them from) and ``contact``.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import torch

from ..errors import CmtError
from ..io import atomic_write_bytes

REQUIRED = ("contact",)


class MapsFileError(CmtError):
    """A maps file is missing, corrupt or inconsistent."""


def save_maps(path: str | Path, maps, **extra) -> Path:
    """Write a maps ``.npz`` atomically.

    maps: an :class:`~cmt_core.maps.ObjectMaps` (its contact, part and direction maps) or a
    dict of arrays; ``extra``: more arrays (``points``, ``normals``, ...), written after them.
    """
    from . import ObjectMaps

    path = Path(path)
    maps = maps.arrays() if isinstance(maps, ObjectMaps) else dict(maps)
    maps.update(extra)
    arrays = {k: (v.detach().cpu().numpy() if isinstance(v, torch.Tensor) else np.asarray(v)) for k, v in maps.items() if v is not None}
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    return atomic_write_bytes(path, buf.getvalue())


def load_maps(path: str | Path) -> dict:
    """Read and check a maps ``.npz``; returns numpy arrays (and strings)."""
    from ..file_kinds import detect_kind, wrong_kind_message

    path = Path(path)
    if not path.is_file():
        raise MapsFileError(f"maps file {path} does not exist; make one with `cmt maps --grasps FILE --out {path.name}`")
    kind = detect_kind(path)
    if kind not in ("maps file", "unknown"):
        hint = "; compute its maps with `cmt maps --grasps FILE --out MAPS.npz`" if kind == "grasp file" else ""
        raise MapsFileError(wrong_kind_message(path, kind, "maps file") + hint)
    try:
        with np.load(path, allow_pickle=False) as data:
            out = {k: data[k] for k in data.files}
    except Exception as exc:  # zip / format errors
        raise MapsFileError(f"{path}: not a readable .npz maps file ({exc})") from exc
    for key in REQUIRED:
        if key not in out:
            raise MapsFileError(f"{path}: missing array {key!r}")
    c = out["contact"]
    if c.ndim == 1:
        c = c[None]
    out["contact"] = c
    b, n = c.shape
    for key, shape in (("points", (n, 3)), ("normals", (n, 3)), ("part", (b, n)), ("direction", (b, n, 3))):
        if key in out and tuple(out[key].shape) != shape:
            if key in ("part", "direction") and out[key].shape == shape[1:]:
                out[key] = out[key][None]
                continue
            raise MapsFileError(f"{path}: {key} has shape {tuple(out[key].shape)}, expected {shape}")
    for key in ("contact", "direction", "points", "normals"):
        if key in out and not np.isfinite(out[key]).all():
            raise MapsFileError(f"{path}: {key} contains NaN or infinity")
    for key in ("hand", "object"):
        if key in out:
            out[key] = str(out[key])
    return out


def compute_grasp_file_maps(grasp_path: str | Path, *, n_points: int = 2048, seed: int = 0, device: str = "cpu") -> dict:
    """Maps of every grasp in a grasp file on its object (needs the file's hand installed)."""
    from ..grasp_file import load_grasp_file
    from ..objects.cloud import ObjectCloud
    from ..plugins import build_registry
    from . import maps_from_hand

    gs = load_grasp_file(grasp_path)
    mesh_path = gs.require_object_path()
    hand = build_registry().load_hand(gs.hand, device=device)
    cloud = ObjectCloud.from_file(mesh_path, n_points, scale=gs.object_scale, seed=seed)
    poses = gs.poses(hand)
    with torch.no_grad():
        state = hand.forward(poses)
        m = maps_from_hand(hand, state, cloud.points, cloud.normals)
    return {
        "points": cloud.points,
        "normals": cloud.normals,
        "contact": m.contact,
        "part": m.part,
        "direction": m.direction,
        "hand": gs.hand,
        "object": str(mesh_path),
    }
