"""Collision primitives of articulated hands: analytic signed distances and surface samples.

A primitive lives in its link's frame at ``origin`` (4, 4). Kinds and sizes (metres):

- ``box``: ``size = (x, y, z)`` full edge lengths, centred at the origin;
- ``sphere``: ``radius``;
- ``cylinder``: ``radius`` and ``length`` along the local z axis, centred;
- ``capsule``: ``radius`` and ``length`` of the straight segment along local z, centred
  (total extent ``length + 2 * radius``);
- ``convex``: a convex polytope, the convex hull of ``vertices`` (frame coordinates); ``dims``
  are the full extent of their box (x, y, z). A piece of a convex decomposition of a link's
  mesh, kept where boxes, spheres, cylinders and capsules do not follow it closely.

A convex piece's signed distance is the largest over its face planes of ``n·p − d`` (unit
outward normal ``n``, offset ``d``): exact inside the piece and on it, a lower bound outside,
where it is exact wherever the nearest point of the piece lies inside a face (off an edge or a
corner the true distance is larger). Penetration terms read only the inside.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Literal, Sequence

import numpy as np
import torch
from torch import Tensor

PrimitiveKind = Literal["box", "sphere", "cylinder", "capsule", "convex"]
KIND_CODES: dict[str, int] = {"box": 0, "sphere": 1, "cylinder": 2, "capsule": 3, "convex": 4}
#: the name of a URDF ``<collision>`` whose mesh is a convex piece cmt keeps as a ``convex``
#: primitive (the simulators take a mesh's convex hull too), not a mesh to fit primitives to
CONVEX_COLLISION = "cmt_convex"
#: a convex piece kept as collision geometry lies within this (m) of its piece's hull
HULL_TOLERANCE = 0.0015
#: most vertices kept of one convex piece (its face planes are about twice as many)
MAX_HULL_VERTICES = 48
#: the offset of the filler planes that pad a hand's convex pieces to one plane count: a filler
#: plane (normal 0) gives n·p − d = −PAD_OFFSET, below every real plane's value
PAD_OFFSET = 1.0e3


@dataclass(frozen=True)
class Primitive:
    """One collision primitive attached to a link."""

    link: str
    kind: PrimitiveKind
    #: box: full edge lengths (x, y, z); sphere: (r, 0, 0); cylinder/capsule: (r, length, 0);
    #: convex: the extent of its vertices' box (x, y, z)
    dims: tuple[float, float, float]
    #: (4, 4) pose in the link frame, row-major nested tuples
    origin: tuple[tuple[float, ...], ...] = ((1, 0, 0, 0), (0, 1, 0, 0), (0, 0, 1, 0), (0, 0, 0, 1))
    #: convex: the (V, 3) points whose convex hull it is, in its own frame (other kinds: empty)
    vertices: tuple[tuple[float, float, float], ...] = ()

    def __post_init__(self):
        if self.kind not in KIND_CODES:
            raise ValueError(f"unknown primitive kind {self.kind!r}; use one of {list(KIND_CODES)}")
        if any(d < 0 for d in self.dims) or not any(d > 0 for d in self.dims):
            raise ValueError(f"primitive on link {self.link!r} has invalid dims {self.dims}")
        if (self.kind == "convex") != bool(self.vertices):
            raise ValueError(f"primitive on link {self.link!r}: a convex piece needs vertices, and only it has them")
        if self.kind == "convex":
            convex_hull(self.vertices)  # raises on a flat or degenerate set

    @property
    def area(self) -> float:
        a, b, c = self.dims
        if self.kind == "convex":
            return float(convex_hull(self.vertices)[2].sum())
        if self.kind == "box":
            return 2 * (a * b + b * c + a * c)
        if self.kind == "sphere":
            return 4 * math.pi * a * a
        if self.kind == "cylinder":
            return 2 * math.pi * a * b + 2 * math.pi * a * a
        return 2 * math.pi * a * b + 4 * math.pi * a * a  # capsule

    def origin_matrix(self) -> np.ndarray:
        return np.asarray(self.origin, dtype=np.float64).reshape(4, 4)


def primitive_origin(rotation: np.ndarray, centre: np.ndarray) -> tuple[tuple[float, ...], ...]:
    """A :attr:`Primitive.origin` from a (3, 3) rotation and a (3,) centre in the link frame."""
    T = np.eye(4)
    T[:3, :3] = rotation
    T[:3, 3] = centre
    return tuple(tuple(float(v) for v in row) for row in T)


def convex_piece(link: str, vertices: np.ndarray, origin=None) -> Primitive:
    """A ``convex`` :class:`Primitive`: the convex hull of (V, 3) ``vertices`` (its own frame;
    ``origin`` places that frame in the link frame, identity by default). Only the hull's own
    vertices are kept."""
    v = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    try:
        from scipy.spatial import ConvexHull

        v = v[np.sort(ConvexHull(v).vertices)]
    except Exception as exc:  # noqa: BLE001 - qhull's errors for flat or too few points
        raise ValueError(f"link {link!r}: a convex piece needs at least 4 points not in one plane ({exc})") from None
    dims = tuple(float(e) for e in v.max(0) - v.min(0))
    return Primitive(link, "convex", dims, origin if origin is not None else Primitive.__dataclass_fields__["origin"].default,
                     tuple(tuple(float(x) for x in row) for row in v))


@lru_cache(maxsize=512)
def convex_hull(vertices: tuple[tuple[float, float, float], ...]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The hull of a convex piece's vertices: (F, 4) face planes (unit outward normal, offset:
    n·p ≤ d inside), coplanar faces merged; (T, 3, 3) triangles wound outwards; (T,) areas."""
    from scipy.spatial import ConvexHull

    v = np.asarray(vertices, dtype=np.float64)
    try:
        hull = ConvexHull(v)
    except Exception as exc:  # noqa: BLE001 - qhull's errors for flat or too few points
        raise ValueError(f"a convex piece needs at least 4 points not in one plane ({exc})") from None
    eq = hull.equations  # n·x + e ≤ 0 inside, n unit
    planes = np.concatenate([eq[:, :3], -eq[:, 3:]], axis=1)
    _, first = np.unique(np.round(planes, 9), axis=0, return_index=True)
    planes = planes[np.sort(first)]
    tri = v[hull.simplices]  # (T, 3, 3)
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    flip = (cross * eq[:, :3]).sum(-1) < 0
    tri[flip] = tri[flip][:, [0, 2, 1]]
    areas = 0.5 * np.linalg.norm(cross, axis=-1)
    for a in (planes, tri, areas):
        a.setflags(write=False)
    return planes, tri, areas


def simplified_hull(points: np.ndarray, tolerance: float = HULL_TOLERANCE,
                    max_vertices: int = MAX_HULL_VERTICES) -> np.ndarray:
    """(V, 3) of the (S, 3) ``points`` whose convex hull lies within ``tolerance`` (m) of theirs,
    at most ``max_vertices``: starting from the extremes along the principal axes, each round
    adds the point farthest outside the hull so far (by its face planes)."""
    from scipy.spatial import ConvexHull

    pts = np.asarray(points, dtype=np.float64)
    pts = pts[ConvexHull(pts).vertices]
    _, _, vt = np.linalg.svd(pts - pts.mean(0), full_matrices=False)
    along = (pts - pts.mean(0)) @ np.concatenate([vt, np.eye(3)]).T  # (V, 6)
    chosen = list(dict.fromkeys(int(i) for i in np.concatenate([along.argmin(0), along.argmax(0)])))
    for i in farthest_point_indices(pts, 8):  # never all in one plane
        if len(chosen) >= 8:
            break
        if int(i) not in chosen:
            chosen.append(int(i))
    while len(chosen) < min(max_vertices, len(pts)):
        try:
            eq = ConvexHull(pts[chosen]).equations
        except Exception:  # noqa: BLE001 - a flat start: add the farthest point from it
            eq = None
        if eq is None:
            far = ((pts[:, None] - pts[chosen][None]) ** 2).sum(-1).min(1)
        else:
            far = (pts @ eq[:, :3].T + eq[:, 3]).max(1)
        far[chosen] = -np.inf
        i = int(np.argmax(far))
        if eq is not None and far[i] <= tolerance:
            break
        chosen.append(i)
    return pts[chosen]


def write_convex_obj(prim: Primitive, path) -> None:
    """Write a convex piece's hull as a Wavefront OBJ file (its own frame, metres)."""
    from pathlib import Path

    _, tri, _ = convex_hull(prim.vertices)
    v = np.asarray(prim.vertices)
    index = {tuple(row): i + 1 for i, row in enumerate(v)}
    lines = [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in v]
    lines += ["f " + " ".join(str(index[tuple(c)]) for c in t) for t in tri]
    Path(path).write_text("# convex piece (cmt)\n" + "\n".join(lines) + "\n")


def read_convex_vertices(path, scale=(1.0, 1.0, 1.0)) -> np.ndarray:
    """(V, 3) vertices of a convex piece's mesh file (any format trimesh reads), scaled."""
    import trimesh

    mesh = trimesh.load(str(path), force="mesh", process=False)
    return np.asarray(mesh.vertices, dtype=np.float64) * np.asarray(scale, dtype=np.float64)


def frame_z_along(direction: np.ndarray) -> np.ndarray:
    """(3, 3) rotation whose z axis is ``direction`` (normalised here): the frame of a
    cylinder or capsule along it."""
    z = direction / np.linalg.norm(direction)
    helper = np.array([0.0, 1.0, 0.0]) if abs(z[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(z, x), z], axis=1)


# --------------------------------------------------------------------- signed distance
def _box(d: Tensor, p: Tensor) -> Tensor:
    q = p.abs() - 0.5 * d
    return q.clamp_min(0).norm(dim=-1) + q.max(dim=-1).values.clamp_max(0)


def _sphere(d: Tensor, p: Tensor) -> Tensor:
    return p.norm(dim=-1) - d[..., 0]


def _cylinder(d: Tensor, p: Tensor) -> Tensor:  # along z
    radial = p[..., :2].norm(dim=-1) - d[..., 0]
    axial = p[..., 2].abs() - 0.5 * d[..., 1]
    qq = torch.stack([radial, axial], dim=-1)
    return qq.clamp_min(0).norm(dim=-1) + qq.max(dim=-1).values.clamp_max(0)


def _capsule(d: Tensor, p: Tensor) -> Tensor:  # along z
    z = p[..., 2].clamp(-0.5 * d[..., 1], 0.5 * d[..., 1])
    seg = torch.stack([p[..., 0], p[..., 1], p[..., 2] - z], dim=-1)
    return seg.norm(dim=-1) - d[..., 0]


#: planes evaluated at once by :func:`_convex` (bounds its memory on many points)
_PLANE_CHUNK = 16


def _convex(planes: Tensor, p: Tensor) -> Tensor:
    """(M', F, 4) face planes, (..., M', N, 3) points → (..., M', N): max_f n_f·p − d_f."""
    out = None
    for lo in range(0, planes.shape[-2], _PLANE_CHUNK):
        pl = planes[:, lo:lo + _PLANE_CHUNK]  # (M', f, 4)
        v = (p @ pl[..., :3].transpose(-1, -2) - pl[:, None, :, 3]).max(dim=-1).values
        out = v if out is None else torch.maximum(out, v)
    return out


#: distance function of each kind code: (M', 1, 3) dims, (..., M', N, 3) points → (..., M', N)
_KIND_DISTANCE = {KIND_CODES["box"]: _box, KIND_CODES["sphere"]: _sphere,
                  KIND_CODES["cylinder"]: _cylinder, KIND_CODES["capsule"]: _capsule}
_CONVEX = KIND_CODES["convex"]


def local_signed_distance(kinds: Tensor, dims: Tensor, p: Tensor, planes: Tensor | None = None) -> Tensor:
    """Signed distance of local points to primitives.

    kinds: (M,) int codes (:data:`KIND_CODES`); dims: (M, 3); p: (..., M, N, 3) points
    expressed in each primitive's frame; planes: (M, F, 4) face planes of the convex pieces
    (:func:`stack_planes`), needed only when a kind is ``convex``. Returns (..., M, N). With
    many points per primitive each kind's formula runs on its own primitives only, which
    costs less than every formula everywhere.
    """
    d = dims[:, None, :]  # (M, 1, 3)
    convex = bool((kinds == _CONVEX).any())
    if convex and planes is None:
        raise ValueError("convex pieces need their face planes: pass planes=")
    if p.shape[-2] < 16:
        # few points per primitive (one per (primitive, point) pair, say): every formula
        # everywhere and a choice per primitive costs less than grouping the primitives
        k = kinds[:, None]
        out = torch.where(k == KIND_CODES["box"], _box(d, p), _sphere(d, p))
        out = torch.where(k == KIND_CODES["cylinder"], _cylinder(d, p), out)
        out = torch.where(k == KIND_CODES["capsule"], _capsule(d, p), out)
        return torch.where(k == _CONVEX, _convex(planes, p), out) if convex else out
    present = torch.unique(kinds).tolist()
    if len(present) == 1 and present[0] != _CONVEX:
        return _KIND_DISTANCE[int(present[0])](d, p)
    parts, order = [], []
    for code in present:
        idx = torch.nonzero(kinds == code).flatten()
        if code == _CONVEX:
            parts.append(_convex(planes.index_select(0, idx), p.index_select(-3, idx)))
        else:
            parts.append(_KIND_DISTANCE[int(code)](d.index_select(0, idx), p.index_select(-3, idx)))
        order.append(idx)
    inverse = torch.argsort(torch.cat(order))
    return torch.cat(parts, dim=-2).index_select(-2, inverse)


# --------------------------------------------------------------------- surface sampling
def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True).clip(1e-12)


def sample_primitive_surface(prim: Primitive, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """``n`` points uniform on a primitive's surface with outward normals, in the LINK frame.

    Returns points (n, 3) and normals (n, 3).
    """
    a, b, c = prim.dims
    if prim.kind == "convex":
        planes, tri, areas = convex_hull(prim.vertices)
        face = rng.choice(len(tri), size=n, p=areas / areas.sum())
        u, v = rng.uniform(size=(2, n))
        fold = u + v > 1  # uniform on the triangle: fold the far half of the square back
        u, v = np.where(fold, 1 - u, u), np.where(fold, 1 - v, v)
        t = tri[face]
        pts = t[:, 0] + u[:, None] * (t[:, 1] - t[:, 0]) + v[:, None] * (t[:, 2] - t[:, 0])
        nrm = _unit(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]))
    elif prim.kind == "sphere":
        nrm = _unit(rng.normal(size=(n, 3)))
        pts = nrm * a
    elif prim.kind == "box":
        ext = np.array([a, b, c]) / 2
        areas = np.array([b * c, b * c, a * c, a * c, a * b, a * b])
        face = rng.choice(6, size=n, p=areas / areas.sum())
        axis = face // 2
        sign = np.where(face % 2 == 0, 1.0, -1.0)
        pts = rng.uniform(-1, 1, size=(n, 3)) * ext
        pts[np.arange(n), axis] = sign * ext[axis]
        nrm = np.zeros((n, 3))
        nrm[np.arange(n), axis] = sign
    else:  # cylinder / capsule, axis z
        r, length = a, b
        side = 2 * math.pi * r * length
        caps = 2 * math.pi * r * r if prim.kind == "cylinder" else 4 * math.pi * r * r
        on_side = rng.uniform(size=n) < side / (side + caps)
        theta = rng.uniform(0, 2 * math.pi, size=n)
        pts = np.zeros((n, 3))
        nrm = np.zeros((n, 3))
        pts[:, 0] = r * np.cos(theta)
        pts[:, 1] = r * np.sin(theta)
        pts[:, 2] = rng.uniform(-length / 2, length / 2, size=n)
        nrm[:, 0] = np.cos(theta)
        nrm[:, 1] = np.sin(theta)
        m = ~on_side
        if prim.kind == "cylinder":
            rad = r * np.sqrt(rng.uniform(size=m.sum()))
            th2 = rng.uniform(0, 2 * math.pi, size=m.sum())
            top = np.where(rng.uniform(size=m.sum()) < 0.5, 1.0, -1.0)
            pts[m] = np.stack([rad * np.cos(th2), rad * np.sin(th2), top * length / 2], -1)
            nrm[m] = np.stack([np.zeros_like(top), np.zeros_like(top), top], -1)
        else:
            hemi = _unit(rng.normal(size=(m.sum(), 3)))
            hemi[:, 2] = np.abs(hemi[:, 2]) * np.where(rng.uniform(size=m.sum()) < 0.5, 1.0, -1.0)
            pts[m] = hemi * r + np.stack([np.zeros(m.sum()), np.zeros(m.sum()), np.sign(hemi[:, 2]) * length / 2], -1)
            nrm[m] = hemi
    o = prim.origin_matrix()
    return pts @ o[:3, :3].T + o[:3, 3], nrm @ o[:3, :3].T


def farthest_point_indices(points: np.ndarray, k: int, seed: int = 0) -> np.ndarray:
    """Indices of ``k`` points chosen by farthest-point sampling (numpy, O(k·n))."""
    n = points.shape[0]
    if k >= n:
        return np.arange(n)
    rng = np.random.default_rng(seed)
    chosen = np.empty(k, dtype=np.int64)
    chosen[0] = rng.integers(n)
    dist = np.full(n, np.inf)
    for i in range(1, k):
        dist = np.minimum(dist, ((points - points[chosen[i - 1]]) ** 2).sum(-1))
        chosen[i] = int(dist.argmax())
    return chosen


def stack_planes(prims: Sequence[Primitive]) -> Tensor | None:
    """(M, F, 4) face planes of the convex pieces among ``prims`` (float64), each padded to the
    largest plane count with filler planes (:data:`PAD_OFFSET`), other kinds all filler; None
    when there is no convex piece."""
    hulls = [convex_hull(p.vertices)[0] if p.kind == "convex" else None for p in prims]
    if all(h is None for h in hulls):
        return None
    f = max(len(h) for h in hulls if h is not None)
    out = np.zeros((len(prims), f, 4))
    out[..., 3] = PAD_OFFSET
    for i, h in enumerate(hulls):
        if h is not None:
            out[i, : len(h)] = h
    return torch.as_tensor(out)


def primitives_to_tensors(prims: Sequence[Primitive], link_index: dict[str, int]) -> dict[str, Tensor]:
    """Stack primitives into tensors: kinds (M,), dims (M, 3), origins (M, 4, 4), links (M,),
    and planes (M, F, 4) when one is convex (:func:`stack_planes`)."""
    out = {
        "kinds": torch.tensor([KIND_CODES[p.kind] for p in prims], dtype=torch.long),
        "dims": torch.tensor([p.dims for p in prims], dtype=torch.float64),
        "origins": torch.tensor(np.stack([p.origin_matrix() for p in prims]), dtype=torch.float64),
        "links": torch.tensor([link_index[p.link] for p in prims], dtype=torch.long),
    }
    planes = stack_planes(prims)
    if planes is not None:
        out["planes"] = planes
    return out


def signed_distances(prims: Sequence[Primitive], points: np.ndarray) -> np.ndarray:
    """(M, S) signed distance (m) of (S, 3) points in the LINK frame to each primitive."""
    o = np.stack([p.origin_matrix() for p in prims])
    local = np.einsum("mji,msj->msi", o[:, :3, :3], np.asarray(points, dtype=np.float64)[None] - o[:, None, :3, 3])
    return local_signed_distance(
        torch.tensor([KIND_CODES[p.kind] for p in prims]), torch.tensor([p.dims for p in prims], dtype=torch.float64),
        torch.as_tensor(local, dtype=torch.float64), stack_planes(prims),
    ).numpy()
