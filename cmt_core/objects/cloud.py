"""Objects as cmt sees them: n surface points with outward normals, in metres.

:class:`ObjectCloud` is where every object enters cmt: a mesh (obj, stl, ply,
glb/gltf, off) or a point cloud (ply without faces; npy or npz arrays; xyz text, one
``x y z [nx ny nz]`` per line) becomes ``N`` evenly spread surface points with outward unit
normals (estimated when the file has none), plus the signed distance the optimiser and
metrics need (:meth:`ObjectCloud.sdf`).

Objects that cannot be grasped are refused with :class:`~cmt_core.errors.MeshError` saying
why and what to do: an empty file (no geometry), an unreadable one (damaged, or not the
format its suffix says), NaN/inf coordinates, all faces degenerate, a single face, fewer
than :data:`MIN_FACES` faces after cleaning, a surface under :data:`MIN_AREA_M2`, a flat
object (thinner than :data:`MIN_THICKNESS_M`: no volume), and a bounding box whose largest
side is over :data:`MAX_EXTENT_M` or under :data:`MIN_EXTENT_M` (wrong units: the message
names the ``--scale`` to pass, e.g. ``--scale 0.001`` for millimetres). A mesh that is not
watertight is used with a :class:`MeshWarning`: its signed distance takes the sign of the
nearest surface's outward side (see :mod:`cmt_core.objects.sdf`).
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np
import torch
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components, dijkstra, minimum_spanning_tree
from scipy.spatial import cKDTree
from torch import Tensor

from ..errors import MeshError
from ..file_kinds import MESH_SUFFIXES
from .readers import empty_geometry_error, ply_normals, read_point_file
from .sdf import GridSDF, ObjectSDF, PointCloudSDF, mesh_sdf

DEFAULT_NUM_POINTS = 2048  #: N, as in the paper (appendix A.3)
MAX_EXTENT_M = 1.0  #: largest bounding-box side a hand can grasp; larger is almost surely wrong units
MIN_EXTENT_M = 0.01  #: smallest largest side (1 cm) a hand can grasp
MIN_FACES = 4  #: fewest faces after cleaning (a tetrahedron: the smallest closed solid)
MIN_AREA_M2 = 1e-4  #: smallest surface area (1 cm²)
MIN_THICKNESS_M = 1e-3  #: an object thinner than this along its thinnest axis is flat (no volume)
MIN_CLOUD_POINTS = 4  #: fewest points of a point cloud (the transfer itself needs 256)
OVERSAMPLE = 4  #: candidates per kept point before farthest-point sampling
NORMAL_NEIGHBOURS = 16  #: k of the PCA normal estimate for point clouds
TANGENT_SIN = 0.25  #: an orientation edge must lie within asin(0.25) ≈ 15° of both tangent planes

POINT_SUFFIXES = (".npy", ".npz", ".xyz")  #: point clouds; a .ply without faces is one too
#: scale factors to suggest for a file in other units: millimetres, centimetres, inches
_UNIT_SCALES = ((0.001, "millimetres"), (0.01, "centimetres"), (0.0254, "inches"))


class MeshWarning(UserWarning):
    """An object is usable but imperfect (not watertight, fewer points than asked...)."""


# ----------------------------------------------------------------------------- sampling
def farthest_point_sampling(points: np.ndarray, n: int, *, seed: int = 0) -> np.ndarray:
    """Indices (n,) of ``n`` points of (M, 3) ``points`` spread by farthest-point sampling."""
    m = len(points)
    if n >= m:
        return np.arange(m)
    rng = np.random.default_rng(seed)
    pts = torch.as_tensor(np.ascontiguousarray(points), dtype=torch.float32)
    chosen = np.empty(n, dtype=np.int64)
    chosen[0] = int(rng.integers(m))
    best = ((pts - pts[chosen[0]]) ** 2).sum(1)
    for i in range(1, n):
        j = int(torch.argmax(best))
        chosen[i] = j
        best = torch.minimum(best, ((pts - pts[j]) ** 2).sum(1))
    return chosen


def estimate_normals(points: np.ndarray, *, k: int = NORMAL_NEIGHBOURS, seed: int = 0) -> np.ndarray:
    """Unit outward normals (M, 3) for a point cloud (M, 3) that has none.

    1. Each normal is the least-variance axis of its ``k`` nearest neighbours (PCA).
    2. Signs are made consistent by propagation along a minimum spanning tree of the k-NN
       graph weighted by 1 − |n_i·n_j| (Hoppe et al. 1992). Only edges along the surface are
       kept (the step between the two points within ~15° of both tangent planes,
       :data:`TANGENT_SIN`): an edge across a wall joins anti-parallel normals and would
       flip one side.
    3. The graph can then fall into pieces (the inside and outside of a mug wall); each piece
       is turned outward by a parity vote: a ray along an outward normal crosses the rest of
       a closed surface an even number of times, and an odd number along the inward one
       (sheets counted among the points near the ray). Where the vote is undecided (an open,
       single-view scan), the piece's normals are turned away from the cloud's centroid.

    Shells thinner than the point spacing (a bowl's or a mug's walls) cannot be oriented
    from points at all: give such objects as meshes, or with their normals. How often the
    orientation agrees with mesh normals is in docs/performance.md.
    """
    m = len(points)
    if m < 3:
        raise MeshError(f"a point cloud needs at least 3 points to estimate normals, got {m}")
    k = int(min(k, m))
    tree = cKDTree(points)
    dists, nbr = tree.query(points, k=k)
    nbr = np.asarray(nbr).reshape(m, k)
    local = points[nbr] - points[nbr].mean(axis=1, keepdims=True)
    cov = np.einsum("mki,mkj->mij", local, local)
    _, vecs = np.linalg.eigh(cov)
    normals = vecs[:, :, 0]  # eigenvector of the smallest eigenvalue
    spacing = float(np.median(np.asarray(dists).reshape(m, k)[:, 1])) if k > 1 else 1e-3

    rows = np.repeat(np.arange(m), k - 1)
    cols = nbr[:, 1:].reshape(-1)
    step = points[cols] - points[rows]
    step /= np.maximum(np.linalg.norm(step, axis=1, keepdims=True), 1e-30)
    along = (np.abs((normals[rows] * step).sum(1)) < TANGENT_SIN) & (
        np.abs((normals[cols] * step).sum(1)) < TANGENT_SIN
    )
    rows, cols = rows[along], cols[along]
    weight = 1.0 - np.abs((normals[rows] * normals[cols]).sum(1)) + 1e-6
    graph = coo_matrix((weight, (rows, cols)), shape=(m, m)).tocsr()
    graph = graph.maximum(graph.T)
    mst = minimum_spanning_tree(graph).tocoo()
    # Propagation without a Python loop: weight each tree edge 1 + K·[normals disagree]; the
    # tree distance from the root is then depth + K·(disagreements on the path), so the
    # number of sign changes along the path is distance // K (K > any depth).
    big = float(m + 1)
    flip = (normals[mst.row] * normals[mst.col]).sum(1) < 0
    tree_graph = coo_matrix((1.0 + big * flip, (mst.row, mst.col)), shape=(m, m)).tocsr()
    tree_graph = tree_graph.maximum(tree_graph.T)
    n_comp, labels = connected_components(tree_graph, directed=False)
    roots = np.array([np.flatnonzero(labels == c)[0] for c in range(n_comp)])
    dist = dijkstra(tree_graph, directed=False, indices=roots, min_only=True)
    flips = np.floor_divide(dist, big).astype(np.int64)
    normals = normals * np.where(flips % 2 == 1, -1.0, 1.0)[:, None]

    rng = np.random.default_rng(seed)
    centre = points.mean(axis=0)
    for c in range(n_comp):
        members = np.flatnonzero(labels == c)
        probe = members if len(members) <= 64 else rng.choice(members, 64, replace=False)
        vote = _parity_vote(points, normals, probe, radius=1.5 * spacing)
        if vote == 0:  # undecided: away from the centroid, by majority
            vote = np.sign((normals[members] * (points[members] - centre)).sum()) or 1.0
        if vote < 0:
            normals[members] = -normals[members]
    return normals / np.linalg.norm(normals, axis=1, keepdims=True)


def _parity_vote(points: np.ndarray, normals: np.ndarray, probe: np.ndarray, *, radius: float) -> float:
    """Σ over probe points of +1 (normal looks outward), −1 (inward) or 0 (can't tell).

    Along a ray from p the surface sheets are the clusters (gap > 2·radius) of the points
    within ``radius`` of the ray. Outward: even count along +n and odd along −n.
    """
    total = 0.0
    for i in probe:
        rel = points - points[i]
        votes = []
        for direction in (normals[i], -normals[i]):
            t = rel @ direction
            off = np.linalg.norm(rel - t[:, None] * direction, axis=1)
            ts = np.sort(t[(off < radius) & (t > 2 * radius)])
            sheets = 0 if len(ts) == 0 else 1 + int((np.diff(ts) > 2 * radius).sum())
            votes.append(sheets % 2)
        if votes == [0, 1]:
            total += 1
        elif votes == [1, 0]:
            total -= 1
    return float(np.sign(total))


# ----------------------------------------------------------------------------- validation
def _check_finite(vertices: np.ndarray, what: str) -> None:
    bad = ~np.isfinite(vertices).all(axis=1)
    if bad.any():
        raise MeshError(
            f"{what} has {int(bad.sum())} of {len(vertices)} points with NaN or inf coordinates; "
            "repair the file (e.g. remove those vertices) before loading it"
        )


def _check_scale(scale: float) -> float:
    scale = float(scale)
    if not np.isfinite(scale) or scale <= 0:
        raise MeshError(f"scale must be a positive number, got {scale}")
    return scale


def _check_extent(vertices: np.ndarray, what: str, scale: float) -> None:
    extent = float((vertices.max(0) - vertices.min(0)).max())
    if extent > MAX_EXTENT_M:
        hint = "pass --scale with the factor that converts the file's units to metres"
        for factor, units in _UNIT_SCALES:
            if MIN_EXTENT_M <= extent * factor <= MAX_EXTENT_M:
                hint = f"if the file is in {units}, pass --scale {factor:g} (giving {extent * factor:.3g} m)"
                break
        raise MeshError(
            f"{what} is {extent:.3g} m across (scale {scale:g}); cmt works in metres and grasps objects "
            f"up to {MAX_EXTENT_M:g} m: {hint}"
        )
    if extent < MIN_EXTENT_M:
        raise MeshError(
            f"{what} is only {extent * 1000:.3g} mm across (scale {scale:g}); a hand grasps objects of at least "
            f"{MIN_EXTENT_M * 100:g} cm. cmt works in metres: if the file is in other units pass --scale with the "
            "factor that converts them to metres"
        )


def _check_thickness(vertices: np.ndarray, what: str) -> None:
    """Refuse a flat object: extent along its thinnest principal axis under :data:`MIN_THICKNESS_M`."""
    centred = vertices - vertices.mean(0)
    _, _, axes = np.linalg.svd(centred, full_matrices=False)
    thin = float(np.ptp(centred @ axes[-1]))
    if thin < MIN_THICKNESS_M:
        raise MeshError(
            f"{what} is flat ({thin * 1000:.3g} mm thick along its thinnest axis, so it has no volume); a hand "
            "needs a solid object: give a closed mesh, or a scan of the whole object, not a single sheet"
        )


def prepare_mesh(mesh, what: str, scale: float):
    """Validated, scaled, outward-wound copy of a trimesh.Trimesh (raises MeshError)."""
    import trimesh

    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    faces = np.asarray(mesh.faces, dtype=np.int64)
    if len(vertices) == 0 or len(faces) == 0:
        raise MeshError(f"{what} is empty ({len(vertices)} vertices, {len(faces)} faces); check the file")
    _check_finite(vertices, what)
    mesh = trimesh.Trimesh(vertices * scale, faces, process=True, validate=False)
    mesh.update_faces(mesh.nondegenerate_faces(height=1e-12))
    mesh.update_faces(mesh.unique_faces())
    mesh.remove_unreferenced_vertices()
    if len(mesh.faces) == 0 or mesh.area <= 0:
        raise MeshError(f"{what}: every face is degenerate (zero area); the mesh has no surface")
    if len(mesh.faces) == 1:
        raise MeshError(
            f"{what} is a single triangle; a hand needs a solid object: give a closed mesh of the whole object"
        )
    if len(mesh.faces) < MIN_FACES:
        raise MeshError(
            f"{what} has only {len(mesh.faces)} faces after removing degenerate and duplicate ones; a graspable "
            f"object needs at least {MIN_FACES} (a closed solid): give a mesh of the whole object"
        )
    _check_extent(np.asarray(mesh.vertices), what, scale)
    if mesh.area < MIN_AREA_M2:
        raise MeshError(
            f"{what} has a surface of only {mesh.area * 1e4:.3g} cm² (under {MIN_AREA_M2 * 1e4:g} cm²); "
            "too little for a hand to touch: check the file's units (--scale) or give the whole object"
        )
    _check_thickness(np.asarray(mesh.vertices), what)
    trimesh.repair.fix_winding(mesh)
    # orientation: Σ area·n·(c − centre) is 3× the volume on a closed mesh and keeps its sign
    # on a nearly closed one; negative means the faces point inward.
    centre = mesh.vertices.mean(axis=0)
    flux = float((mesh.area_faces * (mesh.face_normals * (mesh.triangles_center - centre)).sum(1)).sum())
    if flux < 0:  # a fresh mesh: trimesh's invert() can leave stale cached normals
        mesh = trimesh.Trimesh(np.asarray(mesh.vertices), np.asarray(mesh.faces)[:, ::-1], process=False)
    if not mesh.is_watertight:
        warnings.warn(
            f"{what} is not watertight; inside/outside is taken from the nearest surface's outward "
            "normal, which can be wrong near holes. Repair the mesh for exact penetration values.",
            MeshWarning,
            stacklevel=3,
        )
    return mesh


# ----------------------------------------------------------------------------- the object
@dataclass
class ObjectCloud:
    """An object as N surface points with outward normals (metres), plus its geometry.

    Build one with :meth:`from_file`, :meth:`from_mesh` or :meth:`from_points`.
    """

    points: Tensor  #: (N, 3) float32 surface points, metres
    normals: Tensor  #: (N, 3) float32 unit outward normals
    mesh: object | None = None  #: trimesh.Trimesh (scaled, outward) when known
    source: str | None = None  #: file it came from, if any
    scale: float = 1.0  #: factor applied to the file's coordinates
    #: (M, 3) all points of a point-cloud object (M ≥ N), used for its signed distance
    cloud_points: Tensor | None = None
    cloud_normals: Tensor | None = None  #: (M, 3) their normals
    _sdf_cache: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self):
        for name in ("points", "normals"):
            x = getattr(self, name)
            if not isinstance(x, Tensor):
                x = torch.as_tensor(np.asarray(x), dtype=torch.float32)
                setattr(self, name, x)
            if x.ndim != 2 or x.shape[1] != 3:
                raise MeshError(f"ObjectCloud.{name} must have shape (N, 3), got {tuple(x.shape)}")
        if self.points.shape != self.normals.shape:
            raise MeshError(f"points {tuple(self.points.shape)} and normals {tuple(self.normals.shape)} differ")

    # ------------------------------------------------------------------ constructors
    @classmethod
    def from_file(
        cls, path: str | os.PathLike, n_points: int = DEFAULT_NUM_POINTS, *, scale: float = 1.0, seed: int = 0
    ) -> "ObjectCloud":
        """Load a mesh or point cloud file and sample ``n_points`` points (seeded)."""
        import trimesh

        path = Path(path)
        if not path.exists():
            raise MeshError(f"object file {str(path)!r} does not exist")
        suffix = path.suffix.lower()
        what = f"object {path.name!r}"
        if suffix in POINT_SUFFIXES:
            points, normals = read_point_file(path)
            return cls.from_points(points, normals, n_points, scale=scale, seed=seed, source=str(path))
        if suffix not in MESH_SUFFIXES:
            raise MeshError(
                f"{what}: unsupported file type {suffix!r}; use a mesh ({', '.join(MESH_SUFFIXES)}) "
                f"or a point cloud (.ply, {', '.join(POINT_SUFFIXES)})"
            )
        if path.is_dir():
            raise MeshError(f"{what} is a folder, not a file")
        try:
            geom = trimesh.load(str(path), process=False)
        except Exception as exc:  # trimesh raises many types for unreadable files
            kind = suffix.lstrip(".").upper()
            raise MeshError(
                f"{what} could not be read as {kind} ({exc}); check what the file is and export the object again"
            ) from exc
        if isinstance(geom, trimesh.Scene):
            if not geom.geometry:
                raise empty_geometry_error(path, what)
            meshes = [g for g in geom.dump() if isinstance(g, trimesh.Trimesh)]
            if not meshes:
                clouds = [g for g in geom.dump() if isinstance(g, trimesh.PointCloud)]
                if not clouds:
                    raise MeshError(f"{what} contains neither triangles nor points")
                geom = trimesh.PointCloud(np.concatenate([c.vertices for c in clouds]))
            else:
                geom = trimesh.util.concatenate(meshes)
        if isinstance(geom, trimesh.PointCloud) or (
            isinstance(geom, trimesh.Trimesh) and len(geom.faces) == 0 and len(geom.vertices) > 0
        ):
            points = np.asarray(geom.vertices, dtype=np.float64)
            normals = ply_normals(geom) if suffix == ".ply" else None
            return cls.from_points(points, normals, n_points, scale=scale, seed=seed, source=str(path))
        if not isinstance(geom, trimesh.Trimesh):
            raise MeshError(f"{what}: trimesh returned {type(geom).__name__}, not a mesh or point cloud")
        return cls.from_mesh(geom, n_points, scale=scale, seed=seed, source=str(path))

    @classmethod
    def from_mesh(
        cls, mesh, n_points: int = DEFAULT_NUM_POINTS, *, scale: float = 1.0, seed: int = 0,
        source: str | None = None,
    ) -> "ObjectCloud":
        """Sample ``n_points`` even surface points (area-weighted, then farthest-point)."""
        import trimesh

        scale = _check_scale(scale)
        what = f"object {Path(source).name!r}" if source else "the object mesh"
        mesh = prepare_mesh(mesh, what, scale)
        n_points = int(n_points)
        if n_points < 1:
            raise MeshError(f"n_points must be positive, got {n_points}")
        cand, face_idx = trimesh.sample.sample_surface(mesh, n_points * OVERSAMPLE, seed=seed)
        keep = farthest_point_sampling(cand, n_points, seed=seed)
        points = cand[keep]
        normals = np.asarray(mesh.face_normals)[np.asarray(face_idx)[keep]]
        return cls(
            points=torch.as_tensor(points, dtype=torch.float32),
            normals=torch.as_tensor(normals, dtype=torch.float32),
            mesh=mesh,
            source=source,
            scale=scale,
        )

    @classmethod
    def from_points(
        cls, points, normals=None, n_points: int = DEFAULT_NUM_POINTS, *, scale: float = 1.0, seed: int = 0,
        source: str | None = None,
    ) -> "ObjectCloud":
        """From (M, 3) points and optional (M, 3) normals (estimated and oriented if absent)."""
        scale = _check_scale(scale)
        what = f"point cloud {Path(source).name!r}" if source else "the point cloud"
        points = np.asarray(points, dtype=np.float64)
        if points.ndim != 2 or points.shape[1] != 3:
            raise MeshError(f"{what} must have shape (M, 3), got {points.shape}")
        if len(points) == 0:
            raise MeshError(f"{what} is empty; check the file")
        if len(points) < MIN_CLOUD_POINTS:
            raise MeshError(
                f"{what} has only {len(points)} points; a point cloud of an object needs many "
                "(a scan of its surface), or give a mesh"
            )
        _check_finite(points, what)
        points = points * scale
        _check_extent(points, what, scale)
        _check_thickness(points, what)
        if normals is not None:
            normals = np.asarray(normals, dtype=np.float64)
            if normals.shape != points.shape:
                raise MeshError(f"{what}: normals {normals.shape} do not match points {points.shape}")
        # duplicates would give zero-spacing neighbourhoods; np.unique also sorts (seeded FPS
        # below then makes the choice independent of the file's point order)
        points, first = np.unique(points, axis=0, return_index=True)
        if normals is not None:
            normals = normals[first]
            _check_finite(normals, f"{what} normals")
            length = np.linalg.norm(normals, axis=1)
            if (length < 1e-9).any():
                raise MeshError(
                    f"{what} has {int((length < 1e-9).sum())} zero-length normals; fix them or omit normals"
                )
            normals = normals / length[:, None]
            # the divergence check of prepare_mesh, on points: inward normals are flipped
            if float((normals * (points - points.mean(0))).sum()) < 0:
                normals = -normals
        else:
            normals = estimate_normals(points)
        n_points = int(n_points)
        if n_points < 1:
            raise MeshError(f"n_points must be positive, got {n_points}")
        if len(points) < n_points:
            warnings.warn(
                f"{what} has {len(points)} distinct points, fewer than the {n_points} asked for; "
                "points are repeated to fill the cloud",
                MeshWarning,
                stacklevel=2,
            )
            rng = np.random.default_rng(seed)
            keep = np.concatenate([np.arange(len(points)), rng.integers(0, len(points), n_points - len(points))])
        else:
            keep = farthest_point_sampling(points, n_points, seed=seed)
        return cls(
            points=torch.as_tensor(points[keep], dtype=torch.float32),
            normals=torch.as_tensor(normals[keep], dtype=torch.float32),
            mesh=None,
            source=source,
            scale=scale,
            cloud_points=torch.as_tensor(points, dtype=torch.float32),
            cloud_normals=torch.as_tensor(normals, dtype=torch.float32),
        )

    # ------------------------------------------------------------------ use
    @property
    def num_points(self) -> int:
        return int(self.points.shape[0])

    @property
    def extent(self) -> float:
        """Largest side of the bounding box, metres."""
        return float((self.points.max(0).values - self.points.min(0).values).max())

    def to(self, device: str | torch.device) -> "ObjectCloud":
        """A copy with the tensors on ``device`` (its signed-distance cache is not shared)."""
        return ObjectCloud(
            points=self.points.to(device),
            normals=self.normals.to(device),
            mesh=self.mesh,
            source=self.source,
            scale=self.scale,
            cloud_points=None if self.cloud_points is None else self.cloud_points.to(device),
            cloud_normals=None if self.cloud_normals is None else self.cloud_normals.to(device),
        )

    def transformed(self, matrix) -> "ObjectCloud":
        """A copy moved by the rigid (4, 4) ``matrix``: points, normals, mesh and cloud points
        (its signed-distance cache is not shared)."""
        m = torch.as_tensor(np.asarray(matrix), dtype=self.points.dtype, device=self.points.device)
        r, t = m[:3, :3], m[:3, 3]
        mesh = None
        if self.mesh is not None:
            mesh = self.mesh.copy()
            mesh.apply_transform(np.asarray(matrix, dtype=np.float64))

        def move(x, rotate_only=False):
            if x is None:
                return None
            rr, tt = r.to(x.dtype), t.to(x.dtype)
            return x @ rr.T if rotate_only else x @ rr.T + tt

        return ObjectCloud(
            points=move(self.points),
            normals=move(self.normals, rotate_only=True),
            mesh=mesh,
            source=self.source,
            scale=self.scale,
            cloud_points=move(self.cloud_points),
            cloud_normals=move(self.cloud_normals, rotate_only=True),
        )

    def sdf(self, kind: Literal["auto", "mesh", "grid", "points"] = "auto", *, resolution: int = 96) -> ObjectSDF:
        """The object's signed distance (positive outside), built once and cached.

        ``"auto"``: ``"mesh"`` (exact triangles, :class:`MeshSDF`) when there is a mesh, else
        ``"points"`` (:class:`PointCloudSDF`). ``"grid"``: a dense trilinear grid of
        ``resolution`` voxels along the longest side, pure torch (the GPU-friendly choice).
        Results live on the device of :attr:`points`.
        """
        if kind == "auto":
            kind = "mesh" if self.mesh is not None else "points"
        key = (kind, resolution if kind == "grid" else None)
        if key in self._sdf_cache:
            return self._sdf_cache[key]
        device = self.points.device
        if kind == "mesh":
            if self.mesh is None:
                raise MeshError("this object has no mesh (it is a point cloud); use sdf('points') or sdf('grid')")
            sdf: ObjectSDF = mesh_sdf(self.mesh, device=device)
        elif kind == "points":
            pts = self.cloud_points if self.cloud_points is not None else self.points
            nrm = self.cloud_normals if self.cloud_normals is not None else self.normals
            sdf = PointCloudSDF(pts.cpu().numpy(), nrm.cpu().numpy(), device=device)
        elif kind == "grid":
            base = self.sdf("auto")
            pts = self.cloud_points if self.cloud_points is not None else self.points
            bounds = torch.stack([pts.min(0).values, pts.max(0).values]).cpu().numpy()
            if self.mesh is not None:
                bounds = np.array(self.mesh.bounds)
            sdf = GridSDF(base, bounds, resolution=resolution, device=device)
        else:
            raise ValueError(f"unknown sdf kind {kind!r}; use 'auto', 'mesh', 'grid' or 'points'")
        self._sdf_cache[key] = sdf
        return sdf


def load_object(
    path: str | os.PathLike, n_points: int = DEFAULT_NUM_POINTS, *, scale: float = 1.0, seed: int = 0
) -> ObjectCloud:
    """Shorthand for :meth:`ObjectCloud.from_file`."""
    return ObjectCloud.from_file(path, n_points, scale=scale, seed=seed)
