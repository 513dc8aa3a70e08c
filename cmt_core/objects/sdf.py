"""Fast, differentiable signed distances to an object (the optimiser's inner loop).

Sign convention everywhere in cmt: **positive outside, negative inside**, metres.

Three implementations share one interface (:class:`ObjectSDF`):

- :class:`MeshSDF` (the default for meshes): candidate triangles from a KD-tree over dense
  surface samples (scipy ``cKDTree``, CPU), then the *exact* point-to-triangle distance to each
  candidate (Ericson's closest-point test, vectorised in torch) and the sign from the angle-
  weighted pseudo-normal of the closest feature (face, edge or vertex; Bærentzen & Aanæs
  2005). On a closed, consistently wound mesh this sign is exact; on an open mesh it is the
  sign of the nearest surface's outward side, which is the robust fallback. The distance is
  differentiable w.r.t. the query points; its gradient is the unit vector away from the closest
  surface point (the true SDF gradient).
- :class:`GridSDF`: a dense grid sampled once from a :class:`MeshSDF`, read by trilinear
  interpolation from a table of cell corners (one row gather per point, its exact gradient
  saved for the backward pass): pure torch, so it also runs on the GPU. Less accurate near
  thin parts and sharp edges (see ``benchmarks/bench_sdf.py``). Outside the grid the value
  is the grid value at the clamped point plus the distance to the grid box: continuous and
  positive.
- :class:`PointCloudSDF` (objects known only as points with normals): an implicit moving
  least-squares surface (Kolluri 2008) near the points, blending into the signed distance to
  the nearest point farther away.

``lipschitz`` (an attribute; None where no bound is known): a constant L with
|ς(p) − ς(q)| ≤ L·|p − q| everywhere, which lets grasp recovery skip hand points that provably
stay outside the object (:mod:`cmt_core.recovery.sdf_culling`). A grid's interpolant has the
bound its node values give it; :class:`MeshSDF` (candidate triangles, so not exactly the true
distance) and the moving least-squares surface claim none.

Shapes: ``points (..., 3)`` → distances ``(...)``, e.g. ``(B, N, 3) → (B, N)``.
"""

from __future__ import annotations

import hashlib
import math
from collections import OrderedDict
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
import torch
import torch.nn.functional as F
from scipy.spatial import cKDTree
from torch import Tensor

from ..vec3 import norm3

#: Area-weighted surface samples in the KD-tree of :class:`MeshSDF`, besides one point per
#: face centroid (so no face, however small, lacks a sample).
DEFAULT_SURFACE_SAMPLES = 10_000
#: Candidate triangles per query: the first k distinct faces among the 2k nearest tree
#: points. Measured against trimesh's exact signed distance on 6 YCB meshes (box, pitcher,
#: plate, spatula, scissors, mug; 1024 queries each within 2 cm of the surface): k=2: mean
#: |error| 0.003 mm, max 2.7 mm, sign 99.8%; k=4: mean 0.0005 mm, max 0.6 mm, sign 100%;
#: k=6: mean 0.0002 mm, max 0.6 mm, sign 100%. The rare larger errors are queries whose
#: closest face has none of its tree points among the nearest (long, thin faces).
DEFAULT_CANDIDATES = 6

_TINY = 1e-9  # metres: below this the direction to the closest point is undefined


@dataclass
class SDFQuery:
    """Result of :meth:`ObjectSDF.query` for query points of shape ``(..., 3)``."""

    distance: Tensor  #: (...) signed distance, metres, positive outside; differentiable
    closest: Tensor  #: (..., 3) closest surface point (detached)
    normal: Tensor  #: (..., 3) unit outward surface normal at the closest point (detached)
    gradient: Tensor  #: (..., 3) unit gradient of the signed distance (detached)


@runtime_checkable
class ObjectSDF(Protocol):
    """What grasp recovery and metrics need from an object: a signed distance."""

    def __call__(self, points: Tensor) -> Tensor:
        """(..., 3) points, metres → (...) signed distance, positive outside."""

    def query(self, points: Tensor) -> SDFQuery:
        """Distance plus closest point, normal and gradient."""


def _check_points(points: Tensor) -> Tensor:
    if not isinstance(points, Tensor):
        points = torch.as_tensor(points, dtype=torch.float32)
    if points.shape[-1] != 3:
        raise ValueError(f"query points must have shape (..., 3), got {tuple(points.shape)}")
    # one reduction first: a NaN or inf anywhere makes the sum non-finite (the exact test
    # then rules out a merely overflowing sum)
    if not torch.isfinite(points.sum()) and not torch.isfinite(points).all():
        raise ValueError("query points contain NaN or inf; check the hand pose or inputs")
    return points


# ----------------------------------------------------------------------------- mesh SDF
def _closest_on_triangles(p, a, b, c) -> tuple[tuple[Tensor, Tensor, Tensor], Tensor]:
    """Closest point on triangles (a, b, c) to p (Ericson, Real-Time Collision Detection 5.1.5).

    Each argument is a triple of component tensors ``(x, y, z)`` that broadcast together
    (component layout: the dot products are then plain elementwise arithmetic, ~3× faster
    on CPU than reducing a trailing axis of 3). Returns the closest point as a component
    triple and the feature code int64: 0 face interior, 1/2/3 vertex a/b/c, 4/5/6 edge
    ab/bc/ca (the feature selects the pseudo-normal that gives the sign).
    """

    def dot(u, v):
        return u[0] * v[0] + u[1] * v[1] + u[2] * v[2]

    def sub(u, v):
        return (u[0] - v[0], u[1] - v[1], u[2] - v[2])

    ab, ac, ap = sub(b, a), sub(c, a), sub(p, a)
    d1, d2 = dot(ab, ap), dot(ac, ap)
    bp = sub(p, b)
    d3, d4 = dot(ab, bp), dot(ac, bp)
    cp = sub(p, c)
    d5, d6 = dot(ab, cp), dot(ac, cp)
    vc = d1 * d4 - d3 * d2
    vb = d5 * d2 - d1 * d6
    va = d3 * d6 - d5 * d4

    def safe_div(n: Tensor, d: Tensor) -> Tensor:
        return n / torch.where(d.abs() < 1e-30, torch.full_like(d, 1e-30), d)

    # barycentric weights (v along ab, w along ac); the face interior by default
    denom = va + vb + vc
    v = safe_div(vb, denom)
    w = safe_div(vc, denom)
    code = torch.zeros(v.shape, dtype=torch.int64, device=v.device)

    # regions in reverse priority, so that the first matching test in Ericson's order wins
    zero = torch.zeros_like(v)
    one = torch.ones_like(v)
    e43, e56 = d4 - d3, d5 - d6
    t_bc = safe_div(e43, e43 + e56)
    t_ca = safe_div(d2, d2 - d6)
    t_ab = safe_div(d1, d1 - d3)
    regions = (
        ((va <= 0) & (e43 >= 0) & (e56 >= 0), 1 - t_bc, t_bc, 5),
        ((vb <= 0) & (d2 >= 0) & (d6 <= 0), zero, t_ca, 6),
        ((d6 >= 0) & (d5 <= d6), zero, one, 3),
        ((vc <= 0) & (d1 >= 0) & (d3 <= 0), t_ab, zero, 4),
        ((d3 >= 0) & (d4 <= d3), one, zero, 2),
        ((d1 <= 0) & (d2 <= 0), zero, zero, 1),
    )
    for mask, vv, ww, k in regions:
        v = torch.where(mask, vv, v)
        w = torch.where(mask, ww, w)
        code = torch.where(mask, k, code)
    closest = tuple(a[i] + ab[i] * v + ac[i] * w for i in range(3))
    return closest, code


def _first_unique(faces: Tensor, k: int) -> Tensor:
    """(M, Q) face ids ordered by distance → (M, k): the first k distinct ones per row.

    Rows with fewer than k distinct faces repeat their nearest face (harmless duplicates).
    """
    q = faces.shape[1]
    earlier = torch.tril(torch.ones(q, q, dtype=torch.bool, device=faces.device), -1)
    dup = ((faces.unsqueeze(2) == faces.unsqueeze(1)) & earlier).any(2)
    order = torch.sort(dup.to(torch.int8), dim=1, stable=True).indices[:, :k]
    out = torch.gather(faces, 1, order)
    return torch.where(torch.gather(dup, 1, order), out[:, :1], out)


def _pseudo_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(F, 7, 3) unit pseudo-normals per face: [face, vertex a, b, c, edge ab, bc, ca].

    Vertex normals are angle-weighted sums of face normals, edge normals the sum of the
    faces on that edge (Bærentzen & Aanæs 2005); a boundary edge uses its one face.
    """
    tri = vertices[faces]
    fn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    fn /= np.maximum(np.linalg.norm(fn, axis=1, keepdims=True), 1e-30)
    # corner angles
    angles = np.zeros((len(faces), 3))
    for i in range(3):
        u = tri[:, (i + 1) % 3] - tri[:, i]
        w = tri[:, (i + 2) % 3] - tri[:, i]
        cosang = (u * w).sum(1) / np.maximum(np.linalg.norm(u, axis=1) * np.linalg.norm(w, axis=1), 1e-30)
        angles[:, i] = np.arccos(np.clip(cosang, -1.0, 1.0))
    vn = np.zeros_like(vertices)
    for i in range(3):
        np.add.at(vn, faces[:, i], fn * angles[:, i : i + 1])
    # edges ab, bc, ca of every face
    edges = np.stack([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]], axis=1).reshape(-1, 2)
    edges = np.sort(edges, axis=1)
    _, inverse = np.unique(edges, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    en = np.zeros((inverse.max() + 1, 3))
    np.add.at(en, inverse, np.repeat(fn, 3, axis=0))
    en = en[inverse].reshape(-1, 3, 3)
    out = np.concatenate([fn[:, None], vn[faces], en], axis=1)
    norm = np.linalg.norm(out, axis=-1, keepdims=True)
    # a pseudo-normal that cancels out (folded surface) falls back to the face normal
    out = np.where(norm > 1e-12, out / np.maximum(norm, 1e-30), fn[:, None])
    return out


class MeshSDF:
    """Signed distance to a triangle mesh: KD-tree candidates + exact triangle distances.

    ``mesh``: a ``trimesh.Trimesh`` in metres with outward (consistently wound) faces.
    ``samples``: dense surface samples in the KD-tree, ``candidates``: triangles tested per
    query. Build cost: ~0.1-0.3 s for a 16k-face mesh. Query cost: see ``bench_sdf.py``.
    """

    def __init__(
        self,
        mesh,
        *,
        samples: int = DEFAULT_SURFACE_SAMPLES,
        candidates: int = DEFAULT_CANDIDATES,
        seed: int = 0,
        device: str | torch.device = "cpu",
        dtype: torch.dtype = torch.float32,
    ):
        import trimesh

        vertices = np.asarray(mesh.vertices, dtype=np.float64)
        faces = np.asarray(mesh.faces, dtype=np.int64)
        if len(faces) == 0:
            from ..errors import MeshError

            raise MeshError("cannot build a signed distance for a mesh without faces")
        self.watertight = bool(mesh.is_watertight)
        #: no bound is claimed: the true signed distance to a closed surface is 1-Lipschitz, but
        #: this one tests candidate triangles only, so it can read up to about one sample
        #: spacing more than the truth (and an open mesh's sign can flip between neighbours)
        self.lipschitz: float | None = None
        self.candidates = int(min(candidates, samples + len(faces)))
        # nearest tree points often share a face: query twice as many, keep the first k faces
        self._query_k = int(min(2 * self.candidates, samples + len(faces)))
        pts, face_idx = trimesh.sample.sample_surface(mesh, samples, seed=seed)
        tri = vertices[faces]
        centroids = tri.mean(axis=1)
        tree_points = np.concatenate([centroids, pts], axis=0)
        self._tree_faces = np.concatenate([np.arange(len(faces)), np.asarray(face_idx)]).astype(np.int64)
        self._tree = cKDTree(tree_points)
        self.device = torch.device(device)
        self.dtype = dtype
        self._tri = torch.as_tensor(tri, dtype=dtype, device=self.device)  # (F, 3, 3)
        self._tri_soa = self._tri.reshape(-1, 9).T.contiguous()  # (9, F) component layout
        self._pn = torch.as_tensor(_pseudo_normals(vertices, faces), dtype=dtype, device=self.device)
        self._tree_faces_t = torch.as_tensor(self._tree_faces, device=self.device)
        self.bounds = torch.as_tensor(np.array(mesh.bounds), dtype=dtype, device=self.device)

    def to(self, device: str | torch.device) -> "MeshSDF":
        """Move the triangle tensors to ``device`` (the KD-tree stays on the CPU)."""
        self.device = torch.device(device)
        self._tri = self._tri.to(self.device)
        self._tri_soa = self._tri_soa.to(self.device)
        self._pn = self._pn.to(self.device)
        self._tree_faces_t = self._tree_faces_t.to(self.device)
        self.bounds = self.bounds.to(self.device)
        return self

    def _nearest(self, flat: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """(M, 3) → closest point (M, 3), sign pseudo-normal (M, 3), face normal (M, 3)."""
        q = flat.detach().to(self._tri.device, self._tri.dtype)
        _, idx = self._tree.query(q.cpu().numpy(), k=self._query_k, workers=-1)
        idx = torch.as_tensor(np.asarray(idx).reshape(len(q), -1), device=q.device)
        faces = _first_unique(self._tree_faces_t[idx], self.candidates)  # (M, k)
        tri = self._tri_soa[:, faces]  # (9, M, k): a, b, c in component layout
        qc = tuple(q[:, i : i + 1] for i in range(3))
        cp, code = _closest_on_triangles(qc, tri[0:3], tri[3:6], tri[6:9])
        d2 = (qc[0] - cp[0]) ** 2 + (qc[1] - cp[1]) ** 2 + (qc[2] - cp[2]) ** 2
        best = d2.argmin(dim=1, keepdim=True)  # (M, 1)
        cp = torch.cat([x.gather(1, best) for x in cp], dim=1)
        face = faces.gather(1, best).squeeze(1)
        feat = code.gather(1, best).squeeze(1)
        pn = self._pn[face, feat]
        fn = self._pn[face, 0]
        return cp, pn, fn

    def query(self, points: Tensor) -> SDFQuery:
        points = _check_points(points)
        shape = points.shape[:-1]
        flat = points.reshape(-1, 3)
        with torch.no_grad():
            cp, pn, fn = self._nearest(flat)
        cp, pn, fn = (t.to(flat.device, flat.dtype) for t in (cp, pn, fn))
        diff = flat - cp  # differentiable w.r.t. the points; cp is the envelope's argmin
        dist2 = (diff**2).sum(-1)
        tiny = dist2 < _TINY**2
        safe = torch.where(tiny.unsqueeze(-1), fn, diff)
        dist = safe.norm(dim=-1)
        sign = torch.where((diff * pn).sum(-1) >= 0, 1.0, -1.0).to(flat.dtype)
        signed = torch.where(tiny, (diff * fn).sum(-1), sign * dist)
        with torch.no_grad():
            grad = torch.where(tiny.unsqueeze(-1), fn, sign.unsqueeze(-1) * safe / dist.clamp_min(1e-30).unsqueeze(-1))
        return SDFQuery(
            distance=signed.reshape(shape),
            closest=cp.reshape(*shape, 3),
            normal=pn.reshape(*shape, 3),
            gradient=grad.reshape(*shape, 3),
        )

    def __call__(self, points: Tensor) -> Tensor:
        return self.query(points).distance


# ----------------------------------------------------------------------------- grid SDF
class GridSDF:
    """Dense signed-distance grid over the padded bounding box, trilinear lookups in torch.

    ``resolution``: grid nodes along the longest side (the others keep the voxels cubic).
    ``padding``: metres added around the bounding box. Values come from ``source`` (e.g. a
    :class:`MeshSDF`): exactly at a coarse grid (a quarter of the resolution), then exactly
    again only at the fine nodes within two coarse voxel diagonals of the surface; farther
    nodes keep the coarse interpolation, whose error (≤ one coarse diagonal, the SDF being
    1-Lipschitz) cannot flip their sign. That is ~20× fewer exact evaluations than a full grid.
    """

    def __init__(self, source: ObjectSDF, bounds, *, resolution: int = 96, padding: float = 0.03,
                 device: str | torch.device = "cpu", dtype: torch.dtype = torch.float32):
        if isinstance(bounds, Tensor):
            bounds = bounds.detach().cpu().numpy()
        bounds = torch.as_tensor(np.array(bounds, dtype=np.float64))  # (2, 3) rows [min, max]
        if resolution < 8:
            raise ValueError(f"grid resolution must be at least 8, got {resolution}")
        lo = bounds[0] - padding
        extent = bounds[1] + padding - lo
        voxel = float(extent.max()) / (resolution - 1)
        counts = [int(math.ceil(float(e) / voxel)) + 1 for e in extent]
        hi = lo + voxel * torch.tensor([c - 1 for c in counts], dtype=torch.float64)
        self.voxel = voxel
        self.lo = lo
        self.hi = hi
        self.device = torch.device("cpu")
        self.dtype = torch.float32

        def evaluate(points: Tensor) -> Tensor:
            out = [source(chunk).detach().cpu().float() for chunk in points.split(65536)]
            return torch.cat(out) if out else torch.zeros(0)

        def nodes(shape) -> Tensor:
            axes = [torch.linspace(float(lo[i]), float(hi[i]), shape[i], dtype=torch.float64) for i in range(3)]
            return torch.stack(torch.meshgrid(*axes, indexing="ij"), dim=-1).float().reshape(-1, 3)

        # coarse level, evaluated everywhere; its nodes span the same box
        coarse_counts = [max(4, (c - 1) // 4 + 1) for c in counts]
        self.lo, self.hi = lo.float(), hi.float()
        self._set_nodes(evaluate(nodes(coarse_counts)).reshape(*coarse_counts))
        fine_nodes = nodes(counts)
        estimate = self._lookup(fine_nodes)
        coarse_diag = float(((self.hi - self.lo) / torch.tensor([c - 1 for c in coarse_counts])).norm())
        band = estimate.abs() < 2 * coarse_diag
        values = estimate.clone()
        values[band] = evaluate(fine_nodes[band])
        self.exact_fraction = float(band.float().mean())  #: share of fine nodes evaluated exactly
        self._set_nodes(values.reshape(*counts))
        self.to(device)
        self._cells = self._cells.to(dtype)
        self.dtype = dtype

    def _set_nodes(self, values: Tensor) -> None:
        """Store an (X, Y, Z) grid of node values as a table of cells: row (i, j, k) holds
        the 8 corner values of cell [i, i+1] × [j, j+1] × [k, k+1], corner (dx, dy, dz) at
        column dx + 2 dy + 4 dz, so a lookup reads one contiguous row."""
        v = values.float()
        self._counts = tuple(int(c) for c in v.shape)
        corners = [v[dx : v.shape[0] - 1 + dx, dy : v.shape[1] - 1 + dy, dz : v.shape[2] - 1 + dz]
                   for dz in (0, 1) for dy in (0, 1) for dx in (0, 1)]
        self._cells = torch.stack(corners, dim=-1).reshape(-1, 8).contiguous().to(self.lo.device)
        self.lipschitz = self._lipschitz_bound(v)

    def _lipschitz_bound(self, values: Tensor) -> float:
        """L with |ς(p) − ς(q)| ≤ L·|p − q| for the lookup everywhere (inside and outside the box).

        Inside a cell the derivative along an axis is an interpolation of the node differences
        along that axis, so it is at most the largest |difference| / voxel there (L_i); outside
        the box the clamped axes follow the unit vector away from it instead (≤ 1). Hence
        L = √(Σ_i max(L_i, 1)²): about 2 for grids of exact distances (L_i ≈ 1.0–1.2, the
        coarse nodes far out interpolating a little more steeply than the exact band).
        """
        steps = (self.hi - self.lo).double().cpu() / torch.tensor([c - 1 for c in values.shape], dtype=torch.float64)
        per_axis = [
            float(values.diff(dim=axis).abs().max().double() / steps[axis]) if values.shape[axis] > 1 else 0.0
            for axis in range(3)
        ]
        return math.sqrt(sum(max(l, 1.0) ** 2 for l in per_axis)) * (1 + 1e-5)  # float32 rounding of the lookups

    def to(self, device: str | torch.device) -> "GridSDF":
        self.device = torch.device(device)
        self._cells = self._cells.to(self.device)
        self.lo = self.lo.to(self.device)
        self.hi = self.hi.to(self.device)
        return self

    def _lookup(self, flat: Tensor) -> Tensor:
        lo, hi = self.lo.to(flat.device, flat.dtype), self.hi.to(flat.device, flat.dtype)
        return _GridLookup.apply(flat, self._cells.to(flat.device, flat.dtype), lo, hi, self._counts)

    def query(self, points: Tensor) -> SDFQuery:
        points = _check_points(points)
        shape = points.shape[:-1]
        flat = points.reshape(-1, 3)
        dist = self._lookup(flat)
        with torch.enable_grad():
            q = flat.detach().requires_grad_(True)
            (g,) = torch.autograd.grad(self._lookup(q).sum(), q)
        n = F.normalize(g, dim=-1)
        closest = flat.detach() - dist.detach().unsqueeze(-1) * n
        return SDFQuery(dist.reshape(shape), closest.reshape(*shape, 3), n.reshape(*shape, 3), n.reshape(*shape, 3))

    def __call__(self, points: Tensor) -> Tensor:
        points = _check_points(points)
        return self._lookup(points.reshape(-1, 3)).reshape(points.shape[:-1])


class _GridLookup(torch.autograd.Function):
    """Signed distance from a node grid at (M, 3) points → (M,).

    Inside the grid's box: trilinear interpolation. Outside: the value at the nearest
    point of the box plus the distance to it (continuous, positive). ``cells``: (cells, 8)
    corner values (see :meth:`GridSDF._set_nodes`); ``counts``: node counts (X, Y, Z).

    One row gather per point gives the value and its exact gradient (the derivative of
    the trilinear interpolant, as ``grid_sample``'s backward computes it; outside the box,
    that of the clamped lookup plus the unit vector away from the box), saved for the
    backward pass. On CPUs this is several times faster than ``grid_sample`` forward and
    backward with autograd through the clamping, on the batches recovery uses.
    """

    @staticmethod
    def forward(ctx, points: Tensor, cells: Tensor, lo: Tensor, hi: Tensor, counts: tuple[int, int, int]) -> Tensor:
        inside = torch.clamp(points, lo, hi)
        away = points - inside
        outside = norm3(away)
        size = torch.tensor(counts, dtype=points.dtype, device=points.device) - 1
        g = (inside - lo) * (size / (hi - lo))  # node coordinates, in [0, count − 1]
        cell = torch.minimum(g.floor(), size - 1).clamp_min_(0)
        f = g - cell
        # row of the cell table as one matrix-vector product, exact in floating point while
        # the table has fewer rows than the float's integer range (2^24 in float32)
        exact = points.dtype if cells.shape[0] < 2**24 or points.dtype == torch.float64 else torch.float64
        stride = torch.tensor([(counts[1] - 1) * (counts[2] - 1), counts[2] - 1, 1], dtype=exact, device=points.device)
        row = (cell.to(exact) @ stride).long()
        v = cells.index_select(0, row)  # (M, 8), corner (dx, dy, dz) at dx + 2 dy + 4 dz
        fx, fy, fz = f[:, 0:1], f[:, 1:2], f[:, 2:3]
        x = torch.lerp(v[:, 0::2], v[:, 1::2], fx)  # (M, 4): along x, corners (dy, dz)
        y = torch.lerp(x[:, 0::2], x[:, 1::2], fy)  # (M, 2): along y, corners dz
        value = torch.lerp(y[:, 0], y[:, 1], fz[:, 0]) + outside
        if ctx.needs_input_grad[0]:
            # derivative of the interpolant along each axis: the differences along that axis,
            # interpolated along the other two
            ex = v[:, 1::2] - v[:, 0::2]  # (M, 4)
            ex = torch.lerp(ex[:, 0::2], ex[:, 1::2], fy)  # (M, 2)
            ey = x[:, 1::2] - x[:, 0::2]  # (M, 2)
            grad = torch.stack(
                [torch.lerp(ex[:, 0], ex[:, 1], fz[:, 0]), torch.lerp(ey[:, 0], ey[:, 1], fz[:, 0]), y[:, 1] - y[:, 0]], dim=-1
            ) * (size / (hi - lo))  # per metre
            grad = torch.where(away == 0, grad, 0.0) + away / outside.clamp_min(1e-12)[:, None]
            ctx.save_for_backward(grad)
        return value

    @staticmethod
    def backward(ctx, grad_out: Tensor):
        (gradient,) = ctx.saved_tensors  # (M, 3)
        return grad_out[:, None] * gradient, None, None, None, None


# ----------------------------------------------------------------------------- point-cloud SDF
class PointCloudSDF:
    """Signed distance to a surface known only by points with outward normals.

    Near the points (within ``bandwidth``) the value is the implicit moving least-squares
    distance f(q) = Σ w_i n_i·(q − p_i) / Σ w_i with w_i = exp(−|q − p_i|² / h²) over the
    ``k`` nearest points; farther away it blends smoothly into sign(f)·|q − p_nearest|.
    ``bandwidth`` h defaults to 2× the median nearest-neighbour spacing.
    """

    def __init__(self, points, normals, *, k: int = 8, bandwidth: float | None = None,
                 device: str | torch.device = "cpu", dtype: torch.dtype = torch.float32):
        points = np.asarray(points, dtype=np.float64)
        normals = np.asarray(normals, dtype=np.float64)
        self._tree = cKDTree(points)
        self.k = int(min(k, len(points)))
        if bandwidth is None:
            d, _ = self._tree.query(points, k=2)
            bandwidth = 2.0 * float(np.median(d[:, 1]))
        self.bandwidth = max(float(bandwidth), 1e-6)
        self.device = torch.device(device)
        self.dtype = dtype
        self._p = torch.as_tensor(points, dtype=dtype, device=self.device)
        self._n = torch.as_tensor(normals / np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-30),
                                  dtype=dtype, device=self.device)

    def to(self, device: str | torch.device) -> "PointCloudSDF":
        self.device = torch.device(device)
        self._p = self._p.to(self.device)
        self._n = self._n.to(self.device)
        return self

    def query(self, points: Tensor) -> SDFQuery:
        points = _check_points(points)
        shape = points.shape[:-1]
        flat = points.reshape(-1, 3)
        _, idx = self._tree.query(flat.detach().cpu().numpy(), k=self.k, workers=-1)
        idx = torch.as_tensor(np.asarray(idx).reshape(len(flat), -1), device=self._p.device)
        p = self._p[idx].to(flat.device, flat.dtype)  # (M, k, 3)
        n = self._n[idx].to(flat.device, flat.dtype)
        diff = flat.unsqueeze(1) - p
        r2 = (diff**2).sum(-1)
        h = self.bandwidth
        # weights relative to the nearest point keep exp() from underflowing far away
        w = torch.exp(-(r2 - r2[:, :1].detach()) / (h * h))
        imls = (w * (diff * n).sum(-1)).sum(-1) / w.sum(-1)
        near = r2[:, 0].clamp_min(1e-24).sqrt()
        sign = torch.where(imls.detach() >= 0, 1.0, -1.0).to(flat.dtype)
        t = ((near.detach() - h) / h).clamp(0, 1)
        t = t * t * (3 - 2 * t)  # smoothstep from h to 2h
        dist = (1 - t) * imls + t * sign * near
        with torch.no_grad():
            normal = F.normalize((w.unsqueeze(-1) * n).sum(1), dim=-1)
            closest = flat - dist.unsqueeze(-1) * normal
        return SDFQuery(dist.reshape(shape), closest.reshape(*shape, 3), normal.reshape(*shape, 3),
                        normal.reshape(*shape, 3))

    def __call__(self, points: Tensor) -> Tensor:
        return self.query(points).distance


# ----------------------------------------------------------------------------- cache
_CACHE: "OrderedDict[tuple, MeshSDF]" = OrderedDict()
_CACHE_SIZE = 8


def mesh_sdf(mesh, *, samples: int = DEFAULT_SURFACE_SAMPLES, candidates: int = DEFAULT_CANDIDATES,
             seed: int = 0, device: str | torch.device = "cpu") -> MeshSDF:
    """A :class:`MeshSDF` for ``mesh``, cached by the mesh's vertices and faces (LRU of 8)."""
    h = hashlib.sha1()
    h.update(np.ascontiguousarray(mesh.vertices, dtype=np.float64).tobytes())
    h.update(np.ascontiguousarray(mesh.faces, dtype=np.int64).tobytes())
    key = (h.hexdigest(), samples, candidates, seed, str(torch.device(device)))
    if key in _CACHE:
        _CACHE.move_to_end(key)
        return _CACHE[key]
    sdf = MeshSDF(mesh, samples=samples, candidates=candidates, seed=seed, device=device)
    _CACHE[key] = sdf
    if len(_CACHE) > _CACHE_SIZE:
        _CACHE.popitem(last=False)
    return sdf
