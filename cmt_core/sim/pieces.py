"""Objects given as convex pieces: telling whether pieces are convex, and finding them.

Asset libraries (and DexGraspNet, DexGraspBench) ship objects already decomposed into convex
hulls: an OBJ with one body per hull, or a folder of hull meshes. Such an object must reach
the physics as those pieces, not be decomposed again.
"""

from __future__ import annotations

import numpy as np

CONVEX_TOLERANCE = 1e-4  #: m, how far a piece's face may lie inside its hull and still count as convex


def is_convex_piece(vertices: np.ndarray, faces: np.ndarray | None = None, tol: float = CONVEX_TOLERANCE) -> bool:
    """Whether a piece is convex: every face centre (or vertex) lies on its convex hull."""
    from scipy.spatial import ConvexHull, QhullError

    v = np.asarray(vertices, dtype=np.float64)
    if v.shape[0] < 4 or np.ptp(v, axis=0).min() < 1e-6:
        return False
    try:
        hull = ConvexHull(v)
    except (QhullError, ValueError):
        return False
    probe = v if faces is None or len(faces) == 0 else v[np.asarray(faces)].mean(axis=1)
    depth = probe @ hull.equations[:, :3].T + hull.equations[:, 3]  # (n, F) <= 0 inside
    return bool(np.all(depth.max(axis=1) > -tol))


def all_convex(meshes) -> bool:
    """Whether every ``trimesh.Trimesh`` of ``meshes`` is a convex piece."""
    return all(is_convex_piece(m.vertices, m.faces) for m in meshes)


def convex_components(mesh) -> list[np.ndarray] | None:
    """Vertices of the connected components of ``mesh`` when there are several and each is
    convex (an object that is already a set of convex pieces), else None."""
    if len(mesh.faces) > 200_000:
        return None
    parts = mesh.split(only_watertight=False)
    if len(parts) < 2:
        return None
    if not all(is_convex_piece(p.vertices, p.faces) for p in parts):
        return None
    return [np.asarray(p.vertices, dtype=np.float64) for p in parts]


def obj_bodies(path) -> list:
    """The bodies of an OBJ file (one ``trimesh.Trimesh`` per ``o``/``g`` statement that has
    faces), read directly so that bodies sharing vertex positions stay apart."""
    import trimesh

    vertices: list[list[float]] = []
    bodies: list[list[list[int]]] = [[]]
    with open(path, "r", errors="replace") as f:
        for line in f:
            head = line[:2]
            if head == "v ":
                vertices.append([float(x) for x in line.split()[1:4]])
            elif head in ("o ", "g "):
                if bodies[-1]:
                    bodies.append([])
            elif head == "f ":
                idx = [int(tok.split("/")[0]) for tok in line.split()[1:]]
                idx = [i - 1 if i > 0 else len(vertices) + i for i in idx]
                bodies[-1].extend([idx[0], idx[k], idx[k + 1]] for k in range(1, len(idx) - 1))
    v = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    out = []
    for faces in bodies:
        if not faces:
            continue
        f = np.asarray(faces, dtype=np.int64)
        used, inverse = np.unique(f, return_inverse=True)
        out.append(trimesh.Trimesh(vertices=v[used], faces=inverse.reshape(-1, 3), process=True))
    return out
