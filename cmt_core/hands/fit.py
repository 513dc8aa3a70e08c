"""Collision primitives fitted to a link's collision mesh.

cmt's hands collide through primitives (:mod:`cmt_core.hands.primitives`), whose signed
distance is analytic and differentiable. A URDF link with mesh collision gets primitives
(boxes, cylinders, capsules, spheres) fitted to the union of its meshes, beside any primitives
the link already has. One primitive first:

- the mesh surface is sampled (S points, link frame, metres);
- candidates are built in three frames (the link's own axes, the samples' principal axes,
  their minimum-volume oriented box): a box spanning the samples; a cylinder along each
  axis and a capsule along the longest, their radius a percentile of the samples' distance
  to the axis; a sphere about the box centre;
- the candidate with the smallest symmetric mean deviation wins: mean |signed distance| of
  the mesh samples to the primitive plus mean distance of the primitive's own surface
  samples to the mesh samples.

Where that one primitive is further than :data:`FIT_TOLERANCE` from the mesh at worst (a palm
with a thumb pocket, a phalanx with a pad), the link gets several primitives:

- the mesh is read as its bodies (a convex decomposition is written as one file of several
  closed pieces; an open body stands for its convex hull, a flat one lying on a solid piece, a
  cap meshed apart, adds nothing). The mesh's outer surface is each piece's samples outside
  the other pieces: faces where pieces overlap are inside the solid, not on it;
- each piece (or the whole mesh, when it is one body) is fitted with one primitive, chosen
  from candidates spanning the piece's surface samples and points inside it by the mean
  distance of those surface samples to it plus the mean distance of its own surface outside
  the mesh, and a quarter of the largest of each (its faces inside the mesh, where it meets
  the neighbouring pieces, cost nothing);
- while the union misses the mesh by more than the tolerance, the piece it misses most is cut
  in two (k-means of the points inside it), up to :data:`MAX_PIECES` primitives; the union
  with the smallest worst deviation wins.

Where even the closest union stays over the tolerance and the link is asked for
(``convex=True``, as ``cmt hands new`` does), the mesh's convex pieces themselves are tried:
each piece's convex hull, simplified to at most
:data:`~cmt_core.hands.primitives.MAX_HULL_VERTICES` vertices within
:data:`~cmt_core.hands.primitives.HULL_TOLERANCE` of it
(:func:`~cmt_core.hands.primitives.simplified_hull`), as ``convex`` primitives; they replace
the union when closer.

A union is measured like one primitive: outer-surface samples to the union's signed distance
(the smallest over its primitives), and samples of each primitive's surface that lie outside
the others to the mesh.

The worst deviation (largest of both directions, mm) is reported, so a user knows how far the
model's hand is from the simulator's. ``cmt hands fit-primitives`` runs this on a URDF.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Iterable
from xml.sax.saxutils import escape

import numpy as np

from ..errors import DescriptionError
from .primitives import (
    CONVEX_COLLISION,
    Primitive,
    convex_hull,
    convex_piece,
    farthest_point_indices,
    primitive_origin,
    sample_primitive_surface,
    signed_distances,
    simplified_hull,
    write_convex_obj,
)

#: surface samples drawn from each link's meshes
MESH_SAMPLES = 3000
#: percentiles tried for a capsule's or sphere's radius
RADIUS_PERCENTILES = (70, 85, 95, 100)
#: a fit further than this (m) from its mesh at worst is cut into several primitives
FIT_TOLERANCE = 0.004
#: most primitives fitted to one link's meshes
MAX_PIECES = 12
#: neighbouring pieces of a cut mesh share the samples within this distance (m) of their border
PIECE_OVERLAP = 0.003
#: most convex pieces kept for one link
MAX_CONVEX_PIECES = 8


@dataclass(frozen=True)
class PrimitiveFit:
    """The primitives fitted to one link's collision meshes and how far they are from them."""

    link: str
    primitives: tuple[Primitive, ...]
    meshes: tuple[str, ...]  #: the mesh files, as the URDF names them
    worst_mm: float  #: largest deviation between mesh and primitive surfaces, mm
    mean_mm: float  #: symmetric mean deviation, mm

    @property
    def kind(self) -> str:
        """The primitives' kinds, e.g. ``capsule``, ``box+box+cylinder`` or ``convex piece+convex piece``."""
        return "+".join("convex piece" if p.kind == "convex" else p.kind for p in self.primitives)

    def summary(self) -> str:
        def shape(p):
            extent = ", ".join(f"{d * 1000:.1f}" for d in p.dims if d > 0)
            if p.kind == "convex":
                return f"convex piece ({extent} mm, {len(p.vertices)} vertices)"
            return f"{p.kind} ({extent} mm)"

        shapes = "; ".join(shape(p) for p in self.primitives)
        pieces = f"{len(self.primitives)} primitives: " if len(self.primitives) > 1 else ""
        return (f"{self.link}: {pieces}{shapes} fitted to {', '.join(self.meshes)}; "
                f"mean deviation {self.mean_mm:.1f} mm, worst {self.worst_mm:.1f} mm")


def link_mesh(meshes):
    """The union of one link's collision meshes (a ``trimesh.Trimesh``), in the link frame.

    meshes: :class:`~cmt_core.hands.description.MeshCollision` entries of one link.
    """
    try:
        import trimesh
    except ImportError as exc:  # pragma: no cover - trimesh is a dependency of cmt
        raise DescriptionError("fitting primitives to collision meshes needs trimesh: pip install trimesh") from exc
    parts = []
    for m in meshes:
        if m.path is None:
            raise DescriptionError(
                f"link {m.link!r}: collision mesh {m.filename!r} not found; put the mesh file where the URDF "
                "names it (relative to the URDF) or give the link primitive collision"
            )
        mesh = trimesh.load(str(m.path), force="mesh")
        if mesh.is_empty or len(mesh.faces) == 0:
            raise DescriptionError(f"link {m.link!r}: collision mesh {m.path} is empty; fix or replace the file")
        mesh.apply_scale(np.asarray(m.scale, dtype=np.float64))
        mesh.apply_transform(np.asarray(m.origin, dtype=np.float64))
        parts.append(mesh)
    return trimesh.util.concatenate(parts) if len(parts) > 1 else parts[0]


def mesh_samples(mesh, count: int = MESH_SAMPLES, seed: int = 0, normals: bool = False):
    """(S, 3) points on the surface of a mesh (its vertices and ``count`` area-uniform samples);
    with ``normals``, also their (S, 3) outward normals (face normals, vertex normals)."""
    import trimesh

    points, faces = trimesh.sample.sample_surface(mesh, count, seed=seed)
    pts = np.concatenate([np.asarray(points, dtype=np.float64), np.asarray(mesh.vertices, dtype=np.float64)])
    if not normals:
        return pts
    nrm = np.concatenate([np.asarray(mesh.face_normals, dtype=np.float64)[faces],
                          np.asarray(mesh.vertex_normals, dtype=np.float64)])
    return pts, nrm


def _candidate_axes(pts: np.ndarray) -> list[np.ndarray]:
    """(3, 3) right-handed axis sets (rows) to build candidates in: the link frame's own axes
    (meshes are mostly drawn square to their link), the principal axes of the samples, and
    their minimum-volume oriented box (trimesh), duplicates dropped."""
    sets = [np.eye(3)]
    _, _, vt = np.linalg.svd(pts - pts.mean(0), full_matrices=False)
    sets.append(vt.copy())
    try:
        import trimesh

        T, _ = trimesh.bounds.oriented_bounds(pts)
        sets.append(np.asarray(T, dtype=np.float64)[:3, :3].copy())  # rows: the box axes in the link frame
    except Exception:  # noqa: BLE001 - the oriented box only adds a candidate frame
        pass
    out = []
    for axes in sets:
        if np.linalg.det(axes) < 0:
            axes[2] *= -1
        if not any(np.allclose(np.abs(axes @ o.T), np.eye(3)[perm], atol=1e-6)
                   for o in out for perm in _PERMUTATIONS):
            out.append(axes)
    return out


_PERMUTATIONS = [list(p) for p in ((0, 1, 2), (0, 2, 1), (1, 0, 2), (1, 2, 0), (2, 0, 1), (2, 1, 0))]


def _candidates(link: str, pts: np.ndarray) -> list[Primitive]:
    """Boxes, cylinders and capsules along each axis, and spheres, in each candidate frame."""
    out = []
    for axes in _candidate_axes(pts):
        local = pts @ axes.T  # coordinates along the axes (rows)
        lo, hi = local.min(0), local.max(0)
        mid = (lo + hi) / 2
        centre = mid @ axes
        ext = np.maximum(hi - lo, 1e-4)
        out.append(Primitive(link, "box", tuple(float(e) for e in ext), primitive_origin(axes.T, centre)))
        for k in range(3):  # local z of the primitive along axis k
            i, j = [a for a in range(3) if a != k]
            rot = np.stack([axes[i], axes[j], axes[k]], axis=1)
            if np.linalg.det(rot) < 0:
                rot[:, 0] *= -1
            radial = np.linalg.norm((local - mid)[:, [i, j]], axis=1)
            for q in RADIUS_PERCENTILES:
                r = max(float(np.percentile(radial, q)), 1e-4)
                out.append(Primitive(link, "cylinder", (r, float(ext[k]), 0.0), primitive_origin(rot, centre)))
                if ext[k] - 2 * r > 0 and ext[k] >= ext.max() - 1e-9:
                    out.append(Primitive(link, "capsule", (r, float(ext[k]) - 2 * r, 0.0), primitive_origin(rot, centre)))
        dist = np.linalg.norm(local - mid, axis=1)
        for q in RADIUS_PERCENTILES:
            out.append(Primitive(link, "sphere", (max(float(np.percentile(dist, q)), 1e-4), 0.0, 0.0),
                                 primitive_origin(np.eye(3), centre)))
    return out


def _mesh_distance(prim: Primitive, pts: np.ndarray) -> np.ndarray:
    """(S,) |signed distance| of points (link frame) to a primitive's surface (metres)."""
    return np.abs(signed_distances((prim,), pts)[0])


def _deviation(prim: Primitive, pts: np.ndarray, back_distance, rng: np.random.Generator) -> tuple[float, float]:
    """(mean, worst) symmetric deviation in metres between a primitive and a mesh: mesh samples
    to the primitive's surface, and the primitive's own samples to the mesh (``back_distance``)."""
    there = _mesh_distance(prim, pts)
    own, _ = sample_primitive_surface(prim, 1000, rng)
    back = back_distance(own)
    return float(there.mean() + back.mean()) / 2, float(max(there.max(), back.max()))


def fit_primitive(link: str, points: np.ndarray, mesh=None, seed: int = 0) -> tuple[Primitive, float, float]:
    """Best primitive for (S, 3) mesh surface samples (link frame): (primitive, mean m, worst m).

    Candidates are compared with distances to the nearest sample; given the ``mesh`` itself,
    the winner's deviations are measured to its exact surface.
    """
    from scipy.spatial import cKDTree

    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[0] < 4 or pts.shape[1] != 3:
        raise DescriptionError(f"link {link!r}: need at least 4 mesh points (S, 3) to fit a primitive, got {pts.shape}")
    tree = cKDTree(pts)

    def nearest_sample(q):
        return tree.query(q)[0]

    best = None
    for prim in _candidates(link, pts):
        mean, worst = _deviation(prim, pts, nearest_sample, np.random.default_rng(seed))
        if best is None or mean < best[1]:
            best = (prim, mean, worst)
    if mesh is not None:
        import trimesh

        def to_surface(q):
            return np.abs(trimesh.proximity.closest_point(mesh, q)[1])

        best = (best[0], *_deviation(best[0], pts, to_surface, np.random.default_rng(seed)))
    return best


def _union_distance(prims: tuple[Primitive, ...], pts: np.ndarray) -> np.ndarray:
    """(S,) |signed distance| of points (link frame) to a union of primitives (its smallest SDF)."""
    return np.abs(signed_distances(prims, pts).min(0))


def _exact_union_distance(prims: tuple[Primitive, ...], pts: np.ndarray) -> np.ndarray:
    """:func:`_union_distance` with a convex piece's distance measured to its faces (its own
    signed distance is a lower bound outside it)."""
    sd = signed_distances(prims, pts)
    for i, p in enumerate(prims):
        if p.kind == "convex":
            import trimesh

            _, tri, _ = convex_hull(p.vertices)
            hull = trimesh.Trimesh(tri.reshape(-1, 3), np.arange(len(tri) * 3).reshape(-1, 3))
            hull.merge_vertices()
            o = p.origin_matrix()
            sd[i] = -trimesh.proximity.signed_distance(hull, (pts - o[:3, 3]) @ o[:3, :3])  # trimesh: + inside
    return np.abs(sd.min(0))


def _union_deviation(prims: tuple[Primitive, ...], pts: np.ndarray, back_distance,
                     rng: np.random.Generator) -> tuple[float, float]:
    """(mean, worst) symmetric deviation (m) between a union of primitives and a mesh's samples;
    a primitive's surface inside another primitive is not the union's surface and is skipped."""
    if len(prims) == 1 and prims[0].kind != "convex":
        return _deviation(prims[0], pts, back_distance, rng)
    there = _exact_union_distance(prims, pts)
    area = np.array([p.area for p in prims])
    own = []
    for i, p in enumerate(prims):
        s, _ = sample_primitive_surface(p, max(50, int(2000 * area[i] / area.sum())), rng)
        rest = prims[:i] + prims[i + 1:]
        own.append(s[signed_distances(rest, s).min(0) > -1e-4] if rest else s)
    own = np.concatenate(own)
    back = back_distance(own) if len(own) else np.zeros(1)
    return float(there.mean() + back.mean()) / 2, float(max(there.max(), back.max()))


def _kmeans(pts: np.ndarray, k: int, seed: int = 0, iters: int = 25) -> np.ndarray:
    """(k, 3) cluster centres of points: Lloyd's k-means started from farthest points."""
    centres = pts[farthest_point_indices(pts, k, seed)]
    for _ in range(iters):
        labels = ((pts[:, None] - centres[None]) ** 2).sum(-1).argmin(1)
        new = np.stack([pts[labels == c].mean(0) if (labels == c).any() else centres[c] for c in range(k)])
        if np.allclose(new, centres):
            break
        centres = new
    return centres


def _overlapping_groups(pts: np.ndarray, centres: np.ndarray, margin: float = PIECE_OVERLAP) -> list[np.ndarray]:
    """Each centre's points, those within ``margin`` of being nearer another centre included,
    so that neighbouring pieces overlap instead of leaving a seam between them."""
    d = np.sqrt(((pts[:, None] - centres[None]) ** 2).sum(-1))
    nearest = d.min(1)
    return [pts[d[:, c] <= nearest + margin] for c in range(len(centres))]


def _outside_distance(mesh_pts: np.ndarray, mesh_normals: np.ndarray):
    """A function: points -> how far each lies outside the mesh (0 inside), from the nearest
    mesh sample and its outward normal."""
    from scipy.spatial import cKDTree

    tree = cKDTree(mesh_pts)

    def outside(q):
        dist, i = tree.query(q)
        return np.where(((q - mesh_pts[i]) * mesh_normals[i]).sum(-1) > 0, dist, 0.0)

    return outside


def _fit_piece(link: str, group: np.ndarray, outside, seed: int, volume: np.ndarray | None = None) -> Primitive:
    """Best primitive for one piece of a mesh: mean distance of the piece's outer-surface
    samples to its surface plus mean distance of its own surface outside the mesh, and a
    quarter of the largest of each, so that no corner strays far (its faces inside the mesh,
    where the piece meets its neighbours, cost nothing). Candidates span the piece's surface
    samples and the points inside it (``volume``)."""
    span = group if volume is None or not len(volume) else np.concatenate([group, volume])
    best = None
    for prim in _candidates(link, span):
        rng = np.random.default_rng(seed)
        own, _ = sample_primitive_surface(prim, 400, rng)
        near, out = _mesh_distance(prim, group), outside(own)
        score = float(near.mean() + out.mean() + 0.25 * (near.max() + out.max()))
        if best is None or score < best[1]:
            best = (prim, score)
    return best[0]


def _volume_samples(piece, count: int, seed: int) -> np.ndarray:
    """(N, 3) points inside a closed piece (uniform in its box, kept where inside)."""
    rng = np.random.default_rng(seed)
    lo, hi = piece.bounds
    q = rng.uniform(lo, hi, size=(count * 3, 3))
    try:
        inside = piece.contains(q)
    except Exception:  # noqa: BLE001 - containment needs a closed mesh; a box-full then
        inside = np.ones(len(q), dtype=bool)
    return q[inside][:count]


def _convex_pieces(mesh) -> list:
    """The mesh's bodies (its convex pieces, where it was written as several), each closed: an
    open body by its convex hull; a flat body lying on a solid one (a cap meshed apart) dropped."""
    import trimesh

    m = mesh.copy()
    m.merge_vertices()
    try:
        bodies = m.split(only_watertight=False)
    except Exception:  # noqa: BLE001 - splitting needs a graph library; one body then
        bodies = [m]
    pieces = []
    for body in bodies:
        if len(body.faces) < 4:
            continue
        if body.is_watertight and body.volume > 0:
            pieces.append(body)
            continue
        try:
            pieces.append(body.convex_hull)
        except Exception:  # noqa: BLE001 - a degenerate body (a line) adds no surface
            continue
    solid = [p for p in pieces if p.volume > 1e-9]
    out = list(solid)
    for p in pieces:
        if p.volume > 1e-9:
            continue
        covered = any(float(np.abs(trimesh.proximity.signed_distance(q, p.vertices)).max()) <= 1e-3 or
                      bool((trimesh.proximity.signed_distance(q, p.vertices) >= -1e-3).all()) for q in solid)
        if not covered:
            out.append(p)
    return sorted(out, key=lambda p: -p.area) or [mesh]


def _outer_samples(pieces, seed: int) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
    """Samples of a mesh's outer surface: each piece's samples outside the other pieces (faces
    where pieces overlap are inside the solid, not on it). Returns points, normals and each
    piece's share of them."""
    import trimesh

    total = sum(q.area for q in pieces)
    pts, nrm, shares = [], [], []
    for i, piece in enumerate(pieces):
        own, normals = mesh_samples(piece, count=max(300, int(MESH_SAMPLES * piece.area / total)), seed=seed,
                                    normals=True)
        inside = np.zeros(len(own), dtype=bool)
        for j, other in enumerate(pieces):
            if j != i and other.volume > 1e-9:
                inside |= trimesh.proximity.signed_distance(other, own) > 5e-4  # positive inside
        pts.append(own[~inside])
        nrm.append(normals[~inside])
        shares.append(own[~inside])
    return np.concatenate(pts), np.concatenate(nrm), shares


def fit_primitives(link: str, mesh, seed: int = 0, tolerance: float | None = None,
                   max_pieces: int | None = None, convex: bool = False) -> tuple[tuple[Primitive, ...], float, float]:
    """Primitives for one link's collision mesh (link frame): (primitives, mean m, worst m).

    One primitive where it is within ``tolerance`` of the mesh at worst; otherwise one for
    each piece of the mesh's outer surface, its convex pieces or k-means clusters (see the
    module docstring): the fewest within the tolerance, else the closest. With ``convex``,
    where even the closest stays over the tolerance, the mesh's convex pieces themselves
    (``convex`` primitives, each simplified by
    :func:`~cmt_core.hands.primitives.simplified_hull`) when they come closer.
    """
    import trimesh

    tolerance = FIT_TOLERANCE if tolerance is None else tolerance
    max_pieces = MAX_PIECES if max_pieces is None else max_pieces

    def to_surface(q):
        return np.abs(trimesh.proximity.closest_point(mesh, q)[1])

    with np.errstate(invalid="ignore", divide="ignore"):  # a flat body's volume is 0 / 0
        pieces = _convex_pieces(mesh)
    if len(pieces) > 1:
        pts, normals, shares = _outer_samples(pieces, seed)
    else:
        (pts, normals), shares = mesh_samples(mesh, seed=seed, normals=True), []

    def measure(prims):
        return _union_deviation(prims, pts, to_surface, np.random.default_rng(seed))

    prim, _, _ = fit_primitive(link, pts, seed=seed)
    best = ((prim,), *measure((prim,)))
    if best[2] <= tolerance:
        return best
    best = _greedy_union(link, mesh, pieces, pts, normals, shares, measure, best, tolerance, max_pieces, seed)
    if convex and best[2] > tolerance and len(pieces) <= MAX_CONVEX_PIECES:
        # boxes, spheres, cylinders and capsules stay too far from the mesh: its convex pieces
        with np.errstate(invalid="ignore", divide="ignore"):
            hulls = tuple(convex_piece(link, simplified_hull(np.asarray(p.vertices))) for p in pieces)
        kept = (hulls, *measure(hulls))
        if kept[2] < best[2]:
            best = kept
    return best


def _greedy_union(link, mesh, pieces, pts, normals, shares, measure, best, tolerance, max_pieces, seed):
    """The greedy cuts of :func:`fit_primitives`: start from the mesh's pieces (or the whole),
    fit each, and cut the piece the union misses most in two (k-means of the points inside it)
    until within the tolerance; the closest union (or ``best``, one primitive)."""
    outside = _outside_distance(pts, normals)
    solids = pieces if 1 < len(shares) <= max_pieces else [mesh]
    groups = list(shares) if len(solids) > 1 else [pts]
    volumes = [_volume_samples(p, 1500, seed) for p in solids]
    fitted = [_fit_piece(link, g, outside, seed, v) for g, v in zip(groups, volumes)]
    while True:
        prims = tuple(dict.fromkeys(fitted))
        mean, worst = measure(prims)
        if worst < best[2] - 1e-4:
            best = (prims, mean, worst)
        if best[2] <= tolerance or len(groups) >= max_pieces:
            return best
        misses = [float(_union_distance(prims, g).max()) if len(g) else 0.0 for g in groups]
        rng = np.random.default_rng(seed)
        for i, p in enumerate(fitted):  # a primitive reaching out of the mesh counts for its piece
            own, _ = sample_primitive_surface(p, 300, rng)
            misses[i] = max(misses[i], float(outside(own).max()))
        i = int(np.argmax(misses))
        if len(volumes[i]) < 8:
            return best
        centres = _kmeans(volumes[i], 2, seed)
        halves = _overlapping_groups(groups[i], centres)
        inner = _overlapping_groups(volumes[i], centres, margin=0.0)
        if min(len(h) for h in halves) < 4:
            return best
        groups[i:i + 1], volumes[i:i + 1] = halves, inner
        fitted[i:i + 1] = [_fit_piece(link, h, outside, seed, v) for h, v in zip(halves, inner)]


def fit_link_meshes(facts, links: Iterable[str] | None = None, seed: int = 0,
                    convex: bool = False) -> dict[str, PrimitiveFit]:
    """Fit primitives to the collision meshes of each link of a URDF (:class:`UrdfFacts`)
    that has any.

    links: restrict to these links (e.g. the links a description maps to parts); default all.
    convex: keep a link's convex pieces where primitives stay over the tolerance
    (:func:`fit_primitives`); the URDF written then names their mesh files.
    Returns ``{link: PrimitiveFit}`` in URDF link order.
    """
    wanted = set(facts.mesh_links())
    if links is not None:
        wanted &= set(links)
    out, done = {}, {}
    for link in facts.links:
        if link not in wanted:
            continue
        meshes = [m for m in facts.meshes if m.link == link]
        key = tuple((str(m.path), m.scale, m.origin) for m in meshes)
        if key not in done:  # fingers often share one mesh: fit it once
            done[key] = fit_primitives(link, link_mesh(meshes), seed=seed, convex=convex)
        prims, mean, worst = done[key]
        out[link] = PrimitiveFit(link, tuple(replace(p, link=link) for p in prims), tuple(m.filename for m in meshes),
                                 worst * 1000, mean * 1000)
    return out


def urdf_collision_elements(prim: Primitive, mesh_file: str | None = None, index: int = 0) -> list[str]:
    """URDF ``<collision>`` elements (text) of a primitive; a capsule is written as a cylinder
    and two spheres (the same solid), which every URDF reader understands; a convex piece as
    a ``<collision name="cmt_convex_INDEX">`` naming ``mesh_file`` (its hull, written apart by
    :func:`~cmt_core.hands.primitives.write_convex_obj`)."""
    import math

    def origin(m: np.ndarray) -> str:
        r = m[:3, :3]
        pitch = math.asin(max(-1.0, min(1.0, -r[2, 0])))
        if abs(math.cos(pitch)) > 1e-9:
            roll, yaw = math.atan2(r[2, 1], r[2, 2]), math.atan2(r[1, 0], r[0, 0])
        else:  # gimbal lock
            roll, yaw = math.atan2(-r[1, 2], r[1, 1]), 0.0
        xyz = " ".join(f"{v:.6g}" for v in m[:3, 3])
        return f'<origin xyz="{xyz}" rpy="{roll:.6g} {pitch:.6g} {yaw:.6g}"/>'

    def element(m, geometry, name=""):
        named = f' name="{name}"' if name else ""
        return f"<collision{named}>{origin(m)}<geometry>{geometry}</geometry></collision>"

    o = prim.origin_matrix()
    a, b, c = prim.dims
    if prim.kind == "convex":
        if mesh_file is None:
            raise ValueError(f"link {prim.link!r}: a convex piece is written as a mesh file: give mesh_file")
        return [element(o, f'<mesh filename="{escape(mesh_file, {chr(34): "&quot;"})}"/>', f"{CONVEX_COLLISION}_{index}")]
    if prim.kind == "box":
        return [element(o, f'<box size="{a:.6g} {b:.6g} {c:.6g}"/>')]
    if prim.kind == "sphere":
        return [element(o, f'<sphere radius="{a:.6g}"/>')]
    if prim.kind == "cylinder":
        return [element(o, f'<cylinder radius="{a:.6g}" length="{b:.6g}"/>')]
    out = [element(o, f'<cylinder radius="{a:.6g}" length="{b:.6g}"/>')]
    for s in (-0.5, 0.5):
        m = o.copy()
        m[:3, 3] = o[:3, 3] + o[:3, 2] * s * b
        out.append(element(m, f'<sphere radius="{a:.6g}"/>'))
    return out


#: where :func:`write_fitted_urdf` puts convex pieces' mesh files, relative to the URDF written
CONVEX_DIR = "meshes/convex"


def write_fitted_urdf(urdf: str | Path, fits: dict[str, PrimitiveFit], out: str | Path) -> Path:
    """Copy a URDF with each fitted link's mesh collisions replaced by its primitive(s).

    The link's primitive collisions, visuals and everything else stay as they are, so
    simulators and cmt's model then collide with the same geometry. Convex pieces are written
    as OBJ files under :data:`CONVEX_DIR` beside ``out``.
    """
    import re
    import xml.etree.ElementTree as ET

    out = Path(out)
    tree = ET.parse(str(urdf))
    for link in tree.getroot().findall("link"):
        fit = fits.get(link.get("name"))
        if fit is None:
            continue
        for col in link.findall("collision"):
            geom = col.find("geometry")
            if geom is not None and len(geom) and geom[0].tag == "mesh":
                link.remove(col)
        for i, prim in enumerate(fit.primitives):
            mesh_file = None
            if prim.kind == "convex":
                mesh_file = f"{CONVEX_DIR}/{re.sub(r'[^A-Za-z0-9_.-]', '_', fit.link)}_{i}.obj"
                (out.parent / mesh_file).parent.mkdir(parents=True, exist_ok=True)
                write_convex_obj(prim, out.parent / mesh_file)
            for text in urdf_collision_elements(prim, mesh_file, i):
                link.append(ET.fromstring(text))
    tree.write(str(out), encoding="utf-8", xml_declaration=True)
    return out
