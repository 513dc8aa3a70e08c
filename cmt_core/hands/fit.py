"""Collision primitives fitted to a link's collision mesh.

cmt's hands collide through primitives (:mod:`cmt_core.hands.primitives`), whose signed
distance is analytic and differentiable. A URDF link with mesh collision gets one primitive
(a box, a cylinder, a capsule or a sphere) fitted to the union of its meshes, beside any primitives the
link already has:

- the mesh surface is sampled (S points, link frame, metres);
- candidates are built in three frames (the link's own axes, the samples' principal axes,
  their minimum-volume oriented box): a box spanning the samples; a cylinder along each
  axis and a capsule along the longest, their radius a percentile of the samples' distance
  to the axis; a sphere about the box centre;
- the candidate with the smallest symmetric mean deviation wins: mean |signed distance| of
  the mesh samples to the primitive plus mean distance of the primitive's own surface
  samples to the mesh samples.

The worst deviation (largest of both directions, mm) is reported, so a user knows how far the
model's hand is from the simulator's. ``cmt hands fit-primitives`` runs this on a URDF.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Iterable

import numpy as np
import torch

from ..errors import DescriptionError
from .primitives import KIND_CODES, Primitive, local_signed_distance, sample_primitive_surface

#: surface samples drawn from each link's meshes
MESH_SAMPLES = 3000
#: percentiles tried for a capsule's or sphere's radius
RADIUS_PERCENTILES = (70, 85, 95, 100)


@dataclass(frozen=True)
class PrimitiveFit:
    """The primitive fitted to one link's collision meshes and how far it is from them."""

    link: str
    primitive: Primitive
    meshes: tuple[str, ...]  #: the mesh files, as the URDF names them
    worst_mm: float  #: largest deviation between mesh and primitive surfaces, mm
    mean_mm: float  #: symmetric mean deviation, mm

    def summary(self) -> str:
        dims = ", ".join(f"{d * 1000:.1f}" for d in self.primitive.dims if d > 0)
        return (f"{self.link}: {self.primitive.kind} ({dims} mm) fitted to {', '.join(self.meshes)}; "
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


def mesh_samples(mesh, count: int = MESH_SAMPLES, seed: int = 0) -> np.ndarray:
    """(S, 3) points on the surface of a mesh (its vertices and ``count`` area-uniform samples)."""
    import trimesh

    points, _ = trimesh.sample.sample_surface(mesh, count, seed=seed)
    return np.concatenate([np.asarray(points, dtype=np.float64), np.asarray(mesh.vertices, dtype=np.float64)])


def _frame(rotation: np.ndarray, centre: np.ndarray) -> tuple[tuple[float, ...], ...]:
    out = np.eye(4)
    out[:3, :3] = rotation
    out[:3, 3] = centre
    return tuple(tuple(row) for row in out.tolist())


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
        out.append(Primitive(link, "box", tuple(float(e) for e in ext), _frame(axes.T, centre)))
        for k in range(3):  # local z of the primitive along axis k
            i, j = [a for a in range(3) if a != k]
            rot = np.stack([axes[i], axes[j], axes[k]], axis=1)
            if np.linalg.det(rot) < 0:
                rot[:, 0] *= -1
            radial = np.linalg.norm((local - mid)[:, [i, j]], axis=1)
            for q in RADIUS_PERCENTILES:
                r = max(float(np.percentile(radial, q)), 1e-4)
                out.append(Primitive(link, "cylinder", (r, float(ext[k]), 0.0), _frame(rot, centre)))
                if ext[k] - 2 * r > 0 and ext[k] >= ext.max() - 1e-9:
                    out.append(Primitive(link, "capsule", (r, float(ext[k]) - 2 * r, 0.0), _frame(rot, centre)))
        dist = np.linalg.norm(local - mid, axis=1)
        for q in RADIUS_PERCENTILES:
            out.append(Primitive(link, "sphere", (max(float(np.percentile(dist, q)), 1e-4), 0.0, 0.0),
                                 _frame(np.eye(3), centre)))
    return out


def _mesh_distance(prim: Primitive, pts: np.ndarray) -> np.ndarray:
    """(S,) |signed distance| of points (link frame) to a primitive's surface (metres)."""
    o = prim.origin_matrix()
    local = (pts - o[:3, 3]) @ o[:3, :3]
    return local_signed_distance(
        torch.tensor([KIND_CODES[prim.kind]]), torch.tensor([prim.dims], dtype=torch.float64),
        torch.as_tensor(local, dtype=torch.float64)[None],
    )[0].abs().numpy()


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


def fit_link_meshes(facts, links: Iterable[str] | None = None, seed: int = 0) -> dict[str, PrimitiveFit]:
    """Fit one primitive to the collision meshes of each link of a URDF (:class:`UrdfFacts`)
    that has any.

    links: restrict to these links (e.g. the links a description maps to parts); default all.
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
            mesh = link_mesh(meshes)
            done[key] = fit_primitive(link, mesh_samples(mesh, seed=seed), mesh=mesh, seed=seed)
        prim, mean, worst = done[key]
        out[link] = PrimitiveFit(link, replace(prim, link=link), tuple(m.filename for m in meshes), worst * 1000, mean * 1000)
    return out


def urdf_collision_elements(prim: Primitive) -> list[str]:
    """URDF ``<collision>`` elements (text) of a primitive; a capsule is written as a cylinder
    and two spheres (the same solid), which every URDF reader understands."""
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

    def element(m, geometry):
        return f"<collision>{origin(m)}<geometry>{geometry}</geometry></collision>"

    o = prim.origin_matrix()
    a, b, c = prim.dims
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


def write_fitted_urdf(urdf: str | Path, fits: dict[str, PrimitiveFit], out: str | Path) -> Path:
    """Copy a URDF with each fitted link's mesh collisions replaced by its primitive(s).

    The link's primitive collisions, visuals and everything else stay as they are, so
    simulators and cmt's model then collide with the same geometry.
    """
    import xml.etree.ElementTree as ET

    tree = ET.parse(str(urdf))
    for link in tree.getroot().findall("link"):
        fit = fits.get(link.get("name"))
        if fit is None:
            continue
        for col in link.findall("collision"):
            geom = col.find("geometry")
            if geom is not None and len(geom) and geom[0].tag == "mesh":
                link.remove(col)
        for text in urdf_collision_elements(fit.primitive):
            link.append(ET.fromstring(text))
    out = Path(out)
    tree.write(str(out), encoding="utf-8", xml_declaration=True)
    return out
