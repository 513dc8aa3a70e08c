"""Maps files (``.npz``): what ``cmt maps`` writes and ``cmt recover`` reads (docs/maps_file.md).

Keys: ``points`` (N, 3), ``normals`` (N, 3), one array per map kind of
:mod:`cmt_core.maps.kinds` (``contact`` (B, N), and optionally ``part`` (B, N) int64 and
``direction`` (B, N, 3)), plus ``hand`` and ``object`` (strings) when known; other arrays
(a transfer's ``template_*``) are kept as they are. A user's own predicted maps need only
``points``, ``normals`` (or an object mesh to take them from) and ``contact``.

:func:`read_maps_file` and :func:`write_maps_file` are the one reader and writer of the
format; :func:`cmt_core.maps.load_maps` and :meth:`cmt_core.maps.ObjectMaps.save`, which
give and take an :class:`~cmt_core.maps.ObjectMaps`, build on them.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import torch

from ..errors import CmtError
from ..io import atomic_write_bytes
from .kinds import MAP_KINDS, REQUIRED_MAPS

#: entries kept as strings
STRING_KEYS = ("hand", "object")


class MapsFileError(CmtError):
    """A maps file is missing, corrupt or inconsistent."""


def write_maps_file(path: str | Path, entries: Mapping[str, Any]) -> Path:
    """Write ``entries`` (tensors, arrays or strings; None skipped) as a maps ``.npz``, atomically."""
    arrays = {k: (v.detach().cpu().numpy() if isinstance(v, torch.Tensor) else np.asarray(v))
              for k, v in entries.items() if v is not None}
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    return atomic_write_bytes(Path(path), buf.getvalue())


def read_maps_file(path: str | Path) -> dict[str, Any]:
    """Read and check a maps ``.npz``: numpy arrays (a missing batch axis added) and strings."""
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
    for key in REQUIRED_MAPS:
        if key not in out:
            raise MapsFileError(f"{path}: missing array {key!r}")
    if out["contact"].ndim == 1:
        out["contact"] = out["contact"][None]
    b, n = out["contact"].shape[:2]
    expected = {"points": (n, 3), "normals": (n, 3)}
    expected.update({name: (b, n, *kind.point_shape) for name, kind in MAP_KINDS.items()})
    for key, shape in expected.items():
        if key in out and tuple(out[key].shape) != shape:
            if key in MAP_KINDS and out[key].shape == shape[1:]:
                out[key] = out[key][None]
                continue
            raise MapsFileError(f"{path}: {key} has shape {tuple(out[key].shape)}, expected {shape}")
    floats = [k for k, kind in MAP_KINDS.items() if kind.is_float] + ["points", "normals"]
    for key in floats:
        if key in out and not np.isfinite(out[key]).all():
            raise MapsFileError(f"{path}: {key} contains NaN or infinity")
    for key in STRING_KEYS:
        if key in out:
            out[key] = str(out[key])
    return out
