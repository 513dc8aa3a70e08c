"""The object a simulator grasps: a mesh with the convex pieces the user gave, and the options
a simulator is run with.

An object mesh may be a folder of meshes (pieces) or an OBJ of several bodies; when every
piece is convex, the pieces ride along in ``mesh.metadata["convex_pieces"]``
(:data:`~cmt_core.sim.object_geometry.PIECES_KEY`) and the physics uses them as they are
instead of decomposing the mesh again. ``cmt evaluate``, ``cmt transfer --simulate`` and
the benchmarks that simulate read objects through :func:`load_mesh_with_pieces`.
"""

from __future__ import annotations

import inspect
import warnings
from pathlib import Path

import numpy as np

from ..errors import MeshError
from ..file_kinds import MESH_SUFFIXES
from .object_geometry import PIECES_KEY
from .pieces import all_convex, obj_bodies


def load_object_mesh(grasp_set):
    """The grasp file's object mesh, scaled, as a ``trimesh.Trimesh`` (metres), with its
    convex pieces when it is made of convex pieces (see the module docstring)."""
    path = grasp_set.require_object_path()
    return load_mesh_with_pieces(path, float(grasp_set.object_scale), named_by=str(grasp_set.path))


def load_mesh_with_pieces(path, scale: float = 1.0, named_by: str | None = None):
    """A mesh file, a multi-body OBJ or a folder of meshes as one ``trimesh.Trimesh``, scaled,
    with its convex pieces in ``metadata["convex_pieces"]`` when it is made of convex pieces."""
    import trimesh

    path = Path(path)
    by = f" (named by {named_by})" if named_by else ""
    if path.is_dir():
        files = sorted(f for f in path.iterdir() if f.suffix.lower() in MESH_SUFFIXES)
        if not files:
            raise MeshError(f"object folder {path}{by} holds no mesh files ({', '.join(MESH_SUFFIXES)})")
        pieces = [_read(f) for f in files]
        mesh = pieces[0].copy() if len(pieces) == 1 else trimesh.util.concatenate(pieces)
    elif path.is_file():
        mesh = _read(path)
        pieces = []
        if path.suffix.lower() == ".obj":
            try:
                pieces = obj_bodies(path)
            except (OSError, ValueError, IndexError):
                pieces = []  # an OBJ this reader cannot split: the mesh alone
    else:
        raise MeshError(f"object mesh {path}{by} does not exist")
    if scale != 1.0:
        mesh.apply_scale(scale)
    if len(pieces) > 1 and all_convex(pieces):
        mesh.metadata[PIECES_KEY] = [np.asarray(p.vertices, dtype=np.float64) * scale for p in pieces]
    return mesh


def write_obj_bodies(path, meshes) -> Path:
    """Write ``meshes`` as one OBJ file of several bodies (an ``o`` statement each), the form
    :func:`load_mesh_with_pieces` reads as convex pieces. Returns the path."""
    from ..io import atomic_write_text

    lines, offset = [], 0
    for i, m in enumerate(meshes):
        lines.append(f"o piece{i}")
        lines += [f"v {x:.9f} {y:.9f} {z:.9f}" for x, y, z in np.asarray(m.vertices)]
        lines += [f"f {a + 1 + offset} {b + 1 + offset} {c + 1 + offset}" for a, b, c in np.asarray(m.faces)]
        offset += len(m.vertices)
    return atomic_write_text(Path(path), "\n".join(lines) + "\n")


def has_pieces(mesh) -> bool:
    """Whether ``mesh`` carries convex pieces of its own."""
    return bool(getattr(mesh, "metadata", {}).get(PIECES_KEY))


def transformed_mesh(mesh, matrix):
    """A copy of ``mesh`` moved by the rigid (4, 4) ``matrix``, its convex pieces with it."""
    m = np.asarray(matrix, dtype=np.float64)
    out = mesh.copy()
    out.apply_transform(m)
    if has_pieces(mesh):
        out.metadata[PIECES_KEY] = [np.asarray(p, dtype=np.float64) @ m[:3, :3].T + m[:3, 3] for p in mesh.metadata[PIECES_KEY]]
    return out


def _read(path):
    import trimesh

    try:
        return trimesh.load(str(path), force="mesh")
    except Exception as exc:
        raise MeshError(f"cannot read object mesh {path}: {exc}") from exc


def changed_limits(protocol) -> dict:
    """The fields of ``protocol`` that differ from its kind's defaults (empty for a plain
    protocol, which simulators then get by name)."""
    from .protocols import get_protocol

    default = get_protocol(protocol.name).to_dict()
    return {k: v for k, v in protocol.to_dict().items() if k not in ("name", "trials") and default.get(k) != v}


class SimulatorOptionsWarning(UserWarning):
    """A simulator's loader takes none of the object physics a preset sets."""


def simulator_options(spec, preset) -> dict:
    """The preset's object physics as options, for a simulator whose loader takes them.

    A third-party loader without ``mass``/``density``/``friction`` (nor ``**options``) runs
    with its own values; a :class:`SimulatorOptionsWarning` says so."""
    opts = preset.object.options()
    try:
        params = inspect.signature(spec.loader).parameters.values()
    except (TypeError, ValueError):
        return opts
    if any(p.kind is p.VAR_KEYWORD for p in params) or set(opts) <= {p.name for p in params}:
        return opts
    warnings.warn(f"simulator {spec.name!r} takes no mass/density/friction options; it uses its own",
                  SimulatorOptionsWarning, stacklevel=2)
    return {}
