"""Readers of object files that trimesh does not cover: point clouds (``.npy``, ``.npz``,
``.xyz``), the vertex normals of a ``.ply``, and why a file held no geometry.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import MeshError


def ply_normals(geom) -> np.ndarray | None:
    """(V, 3) vertex normals stored in a trimesh-loaded ``.ply`` (``nx ny nz``), or None."""
    raw = (getattr(geom, "metadata", None) or {}).get("_ply_raw", {})
    data = raw.get("vertex", {}).get("data") if isinstance(raw, dict) else None
    if data is None:
        return None
    try:  # a dict of columns or a structured array: both index by field name
        cols = [np.asarray(data[c], dtype=np.float64).reshape(-1) for c in ("nx", "ny", "nz")]
    except (KeyError, ValueError, IndexError):
        return None
    return np.stack(cols, axis=1)


#: first words of the lines of a text mesh file that carry no geometry
_TEXT_NON_GEOMETRY = ("#", "solid", "endsolid", "off", "mtllib", "o ", "g ", "s ", "usemtl")


def empty_geometry_error(path: Path, what: str) -> MeshError:
    """Why trimesh found nothing in ``path``: an empty file, or one it cannot read."""
    raw = path.read_bytes()
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        text = None
    if text is not None:
        lines = [ln.strip().lower() for ln in text.splitlines()]
        if not [ln for ln in lines if ln and not ln.startswith(_TEXT_NON_GEOMETRY)]:
            return MeshError(f"{what} contains no geometry (the file is empty); export the object again")
    kind = path.suffix.lower().lstrip(".").upper()
    return MeshError(
        f"{what} could not be read as {kind}: {len(raw)} bytes but no vertices or faces in that format "
        f"(a damaged file, or not really {kind}); check what the file is and export the object again"
    )


def read_xyz(path: Path, what: str) -> tuple[np.ndarray, np.ndarray | None]:
    """An .xyz text cloud: one point per line, ``x y z`` then optionally ``nx ny nz``.

    Values are separated by spaces, tabs or commas; lines starting with ``#`` are comments.
    Columns 4-6 are read as normals when every row of them has unit length (within 5 %);
    otherwise (colours, intensities) the columns after ``x y z`` are ignored and normals are
    estimated.
    """
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise MeshError(
            f"{what} could not be read as XYZ: it is not text (one 'x y z [nx ny nz]' per line)"
        ) from None
    rows = []
    for number, line in enumerate(text.splitlines(), start=1):
        line = line.split("#", 1)[0].replace(",", " ").strip()
        if not line:
            continue
        try:
            rows.append([float(v) for v in line.split()])
        except ValueError:
            raise MeshError(
                f"{what} could not be read as XYZ: line {number} is not numbers ({line[:40]!r}); the format is "
                "one 'x y z [nx ny nz]' per line"
            ) from None
    if not rows:
        raise MeshError(f"{what} contains no geometry (the file is empty); export the object again")
    widths = {len(r) for r in rows}
    if len(widths) != 1 or min(widths) < 3:
        raise MeshError(
            f"{what} could not be read as XYZ: rows have {sorted(widths)} values; every line needs "
            "'x y z' or 'x y z nx ny nz'"
        )
    arr = np.asarray(rows, dtype=np.float64)
    points = arr[:, :3]
    if arr.shape[1] >= 6:
        length = np.linalg.norm(arr[:, 3:6], axis=1)
        if np.all(np.abs(length - 1.0) < 0.05):
            return points, arr[:, 3:6]
    return points, None


def read_point_file(path: Path) -> tuple[np.ndarray, np.ndarray | None]:
    """(M, 3) points and optional (M, 3) normals from .npy ((M, 3) or (M, 6)), .npz or .xyz."""
    what = f"point cloud {path.name!r}"
    if path.suffix.lower() == ".xyz":
        return read_xyz(path, what)
    try:
        if path.suffix.lower() == ".npy":
            arr = np.load(path, allow_pickle=False)
            return split_array(arr, what)
        with np.load(path, allow_pickle=False) as z:
            keys = list(z.keys())
            pkey = next((k for k in ("points", "xyz", "pc", "vertices") if k in z), None)
            if pkey is None:
                if len(keys) == 1:
                    return split_array(z[keys[0]], what)
                raise MeshError(f"{what}: no 'points' array among {keys}; save points as 'points' (and 'normals')")
            nkey = next((k for k in ("normals", "normal", "nrm") if k in z), None)
            pts = np.asarray(z[pkey], dtype=np.float64)
            nrm = None if nkey is None else np.asarray(z[nkey], dtype=np.float64)
            if pts.ndim == 2 and pts.shape[1] == 6 and nrm is None:
                return split_array(pts, what)
            return pts, nrm
    except MeshError:
        raise
    except Exception as exc:
        raise MeshError(f"{what} could not be read: {exc}") from exc


def split_array(arr: np.ndarray, what: str) -> tuple[np.ndarray, np.ndarray | None]:
    arr = np.asarray(arr, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] not in (3, 6):
        raise MeshError(f"{what} must be an (M, 3) or (M, 6) [xyz, normal] array, got shape {arr.shape}")
    return (arr[:, :3], arr[:, 3:]) if arr.shape[1] == 6 else (arr, None)
