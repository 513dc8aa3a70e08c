"""Watertight, face-labelled building blocks and the label-keeping union.

Every generator builds an object from closed parts (:class:`Part`: vertices, faces and one
semantic label per face) made by the functions here:

- :func:`lathe` — a profile ``(r, h)`` turned about an axis (bottles, mugs, barrels); each
  profile segment carries its own label, so one lathe can hold base, body, rim and interior.
- :func:`sweep` — a tube with a (super-)elliptic cross-section along a 3-D path (handles,
  spouts, temples, headbands), with flat or domed ends.
- :func:`blob` — a superellipsoid (rounded boxes, knobs, grips, buttons).
- :func:`extrude` — a 2-D outline (with holes) extruded along +z (blades, lens rims, frames).
- :func:`hull` — the convex hull of points (wedges, phone slabs).

:func:`assemble` unions the parts (and subtracts cutters) with manifold3d. Each input
triangle gets a ``face_id``; manifold carries it to every output triangle cut from it, so the
labels survive the boolean exactly (no nearest-surface guessing).

Units are metres. Faces are wound counter-clockwise seen from outside (positive volume).
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import trimesh

from ...errors import MeshError

#: 4x4 transform local (x, y, z) → world (x, −z, y): a 2-D outline drawn in the world
#: xz-plane and extruded along local z ends up extruded along world y
XZ_PLANE = np.array([[1.0, 0, 0, 0], [0, 0, -1.0, 0], [0, 1.0, 0, 0], [0, 0, 0, 1.0]])

# ----------------------------------------------------------------------------- parts


@dataclass(frozen=True, eq=False)
class Part:
    """A closed, consistently wound triangle mesh whose faces carry semantic labels."""

    vertices: np.ndarray  #: (V, 3) float64, metres
    faces: np.ndarray  #: (F, 3) int64, counter-clockwise seen from outside
    labels: np.ndarray  #: (F,) str, the semantic part of each face

    def transform(self, matrix: np.ndarray) -> Part:
        """This part under a 4×4 (or 3×3 linear) transform; a mirror keeps the winding."""
        m = np.asarray(matrix, dtype=float)
        if m.shape == (3, 3):
            m4 = np.eye(4)
            m4[:3, :3] = m
            m = m4
        v = self.vertices @ m[:3, :3].T + m[:3, 3]
        faces = self.faces if np.linalg.det(m[:3, :3]) > 0 else self.faces[:, ::-1]
        return Part(v, np.ascontiguousarray(faces), self.labels)

    def translate(self, offset: Sequence[float]) -> Part:
        return Part(self.vertices + np.asarray(offset, float), self.faces, self.labels)

    def scale(self, factors: Sequence[float] | float) -> Part:
        return self.transform(np.diag(np.broadcast_to(np.asarray(factors, float), (3,))))

    def relabel(self, label: str) -> Part:
        return Part(self.vertices, self.faces, np.full(len(self.faces), label, dtype=object))

    def relabel_where(self, mask_fn: Callable[[np.ndarray, np.ndarray], np.ndarray],
                      label: str) -> Part:
        """Relabel faces where ``mask_fn(centroids (F,3), normals (F,3)) -> (F,) bool``."""
        tri = self.vertices[self.faces]
        cent = tri.mean(axis=1)
        nrm = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-15)
        labels = self.labels.copy()
        labels[np.asarray(mask_fn(cent, nrm), bool)] = label
        return Part(self.vertices, self.faces, labels)

    @property
    def bounds(self) -> np.ndarray:
        return np.stack([self.vertices.min(0), self.vertices.max(0)])


def _labels(labels: str | Sequence[str], n: int) -> np.ndarray:
    if isinstance(labels, str):
        return np.full(n, labels, dtype=object)
    out = np.asarray(list(labels), dtype=object)
    if len(out) != n:
        raise ValueError(f"expected {n} labels, got {len(out)}")
    return out


def _oriented(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """``faces`` wound so that the enclosed (signed) volume is positive."""
    tri = vertices[faces]
    vol = np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() / 6.0
    return faces if vol > 0 else np.ascontiguousarray(faces[:, ::-1])


def rotation(axis: Sequence[float], angle: float) -> np.ndarray:
    """4×4 rotation of ``angle`` radians about ``axis`` (through the origin)."""
    return trimesh.transformations.rotation_matrix(angle, np.asarray(axis, float))


def translation(offset: Sequence[float]) -> np.ndarray:
    m = np.eye(4)
    m[:3, 3] = offset
    return m


# Axis permutations that send the local lathe/extrude axis z to a world axis. Cyclic, so
# they are rotations (det +1): local (x, y, z) -> world.
_AXIS_PERM = {"z": (0, 1, 2), "x": (1, 2, 0), "y": (2, 0, 1)}


def _to_axis(v: np.ndarray, axis: str) -> np.ndarray:
    """Local points (…, 3) with axis z mapped so that local z lies along world ``axis``.

    ``x``: local (x, y, z) -> world (z, x, y); ``y``: local (x, y, z) -> world (y, z, x).
    """
    if axis not in _AXIS_PERM:
        raise ValueError(f"axis must be 'x', 'y' or 'z', got {axis!r}")
    out = np.empty_like(v)
    for local, world in enumerate(_AXIS_PERM[axis]):
        out[..., world] = v[..., local]
    return out


# ----------------------------------------------------------------------------- profiles


class Profile:
    """A lathe profile built point by point: ``(r, h)`` with one label per segment.

    Start on the axis (``r = 0``), walk the outline, end on the axis; :func:`lathe` turns it
    into a closed surface. Consecutive duplicate points are dropped.
    """

    def __init__(self, r: float, h: float):
        self.points: list[tuple[float, float]] = [(float(r), float(h))]
        self.labels: list[str] = []

    @property
    def last(self) -> tuple[float, float]:
        return self.points[-1]

    def to(self, r: float, h: float, label: str) -> Profile:
        pr, ph = self.points[-1]
        if abs(pr - r) + abs(ph - h) > 1e-9:
            self.points.append((float(r), float(h)))
            self.labels.append(label)
        return self

    def curve(self, rs: Sequence[float], hs: Sequence[float], label: str | Sequence[str]) -> Profile:
        rs, hs = np.asarray(rs, float), np.asarray(hs, float)
        labs = [label] * len(rs) if isinstance(label, str) else list(label)
        for r, h, lab in zip(rs, hs, labs):
            self.to(r, h, lab)
        return self

    def arc(self, cr: float, ch: float, radius: float, a0: float, a1: float, label: str,
            n: int = 6) -> Profile:
        """Arc about centre ``(cr, ch)`` from angle ``a0`` to ``a1`` (radians, from +r)."""
        t = np.linspace(a0, a1, n + 1)
        return self.curve(cr + radius * np.cos(t), ch + radius * np.sin(t), label)

    def round_to(self, r: float, h: float, label: str, n: int = 6) -> Profile:
        """Half circle from the current point to ``(r, h)``, bulging to the left of the
        step (over the top when stepping inwards): a rounded rim or lip."""
        p0, p1 = np.asarray(self.points[-1]), np.array([r, h], float)
        c = 0.5 * (p0 + p1)
        a0 = np.arctan2(*(p0 - c)[::-1])
        return self.arc(c[0], c[1], 0.5 * np.linalg.norm(p1 - p0), a0, a0 + np.pi, label, n)

    def arrays(self) -> tuple[np.ndarray, list[str]]:
        return np.asarray(self.points, float), list(self.labels)


def smooth_curve(xs: Sequence[float], ys: Sequence[float], n: int) -> tuple[np.ndarray, np.ndarray]:
    """``n`` points of a shape-preserving (PCHIP) interpolant through ``(xs, ys)``."""
    from scipy.interpolate import PchipInterpolator

    xs = np.asarray(xs, float)
    f = PchipInterpolator(xs, np.asarray(ys, float))
    x = np.linspace(xs[0], xs[-1], n)
    return x, f(x)


# ----------------------------------------------------------------------------- primitives


def lathe(profile: np.ndarray | Profile, labels: str | Sequence[str] | None = None, *,
          sections: int = 48, closed: bool = False, axis: str = "z",
          scale: tuple[float, float] = (1.0, 1.0),
          modulate: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None) -> Part:
    """Surface of revolution of ``profile`` (M, 2) columns ``(r, h)``.

    Open profile (``closed=False``): it must start and end on the axis (``r = 0``) with
    ``r > 0`` in between; the ends become poles, so the surface is closed (genus 0).
    Closed profile (``closed=True``): a loop with ``r > 0`` everywhere (a ring, genus 1).
    ``labels`` has one entry per segment (M − 1 open, M closed) or is one string.
    ``scale`` stretches the two radial axes (an elliptic section); ``modulate(theta, h)``
    multiplies the radius per vertex (flutes, knurls, squarish bottles).
    """
    if isinstance(profile, Profile):
        profile, labels = profile.arrays()
    prof = np.asarray(profile, float)
    m = len(prof)
    nseg = m if closed else m - 1
    labs = _labels(labels, nseg)
    r, h = prof[:, 0].copy(), prof[:, 1]
    if closed:
        if np.any(r <= 0):
            raise ValueError("a closed lathe profile must stay off the axis (r > 0)")
        pole = np.zeros(m, bool)
    else:
        if abs(r[0]) > 1e-9 or abs(r[-1]) > 1e-9:
            raise ValueError("an open lathe profile must start and end on the axis (r = 0)")
        r[0] = r[-1] = 0.0
        if np.any(r[1:-1] <= 0):
            raise ValueError("an open lathe profile must stay off the axis between its ends")
        pole = np.zeros(m, bool)
        pole[0] = pole[-1] = True
    theta = np.linspace(0.0, 2 * np.pi, sections, endpoint=False)
    c, s = np.cos(theta), np.sin(theta)
    verts: list[np.ndarray] = []
    start = np.zeros(m, int)
    count = 0
    for i in range(m):
        start[i] = count
        if pole[i]:
            verts.append(np.array([[0.0, 0.0, h[i]]]))
            count += 1
        else:
            f = modulate(theta, np.full(sections, h[i])) if modulate is not None else 1.0
            rr = r[i] * f
            verts.append(np.stack([rr * c * scale[0], rr * s * scale[1], np.full(sections, h[i])], 1))
            count += sections
    vertices = np.concatenate(verts)
    k = np.arange(sections)
    k1 = (k + 1) % sections
    faces, flabels = [], []
    for i in range(nseg):
        j = (i + 1) % m
        if pole[i] and pole[j]:
            raise ValueError("two consecutive profile points on the axis")
        if pole[i]:
            tri = np.stack([np.full(sections, start[i]), start[j] + k1, start[j] + k], 1)
        elif pole[j]:
            tri = np.stack([start[i] + k, start[i] + k1, np.full(sections, start[j])], 1)
        else:
            a, b = start[i] + k, start[i] + k1
            cc, d = start[j] + k1, start[j] + k
            tri = np.concatenate([np.stack([a, b, cc], 1), np.stack([a, cc, d], 1)])
        faces.append(tri)
        flabels.append(np.full(len(tri), labs[i], dtype=object))
    faces_a = np.concatenate(faces).astype(np.int64)
    vertices = _to_axis(vertices, axis)
    return Part(vertices, _oriented(vertices, faces_a), np.concatenate(flabels))


def _superellipse(n: int, exponent: float) -> tuple[np.ndarray, np.ndarray]:
    t = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    c, s = np.cos(t), np.sin(t)
    e = 2.0 / exponent
    return np.sign(c) * np.abs(c) ** e, np.sign(s) * np.abs(s) ** e


def sweep(path: np.ndarray, a: float | Sequence[float], b: float | Sequence[float] | None = None,
          *, label: str, sides: int = 16, exponent: float = 2.0,
          binormal: Sequence[float] | None = None,
          round_ends: tuple[bool, bool] = (False, False)) -> Part:
    """Tube along ``path`` (K, 3) with a superellipse section of half-axes ``a``, ``b``.

    ``a`` lies along the path's normal N, ``b`` along its binormal B (both (K,) or scalars).
    With ``binormal`` given (a planar path's plane normal), B is that vector made
    perpendicular to the tangent, which fixes how an elliptic section is turned; otherwise
    frames are parallel-transported. ``exponent`` 2 is an ellipse, larger is boxier.
    Ends are flat caps, or domes (depth = mean half-axis) where ``round_ends`` says so.
    The path must bend gently (curvature radius > a) or the tube folds on itself.
    """
    p = np.asarray(path, float)
    k = len(p)
    aa = np.broadcast_to(np.asarray(a, float), (k,)).copy()
    bb = np.broadcast_to(np.asarray(aa if b is None else b, float), (k,)).copy()
    t = np.gradient(p, axis=0)
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    n_ = np.empty_like(p)
    b_ = np.empty_like(p)
    if binormal is not None:
        b0 = np.asarray(binormal, float)
        for i in range(k):
            bi = b0 - np.dot(b0, t[i]) * t[i]
            bi /= np.linalg.norm(bi)
            b_[i] = bi
            n_[i] = np.cross(bi, t[i])
    else:
        ref = np.array([0.0, 0.0, 1.0]) if abs(t[0, 2]) < 0.9 else np.array([1.0, 0.0, 0.0])
        ni = np.cross(ref, t[0])
        for i in range(k):
            ni = ni - np.dot(ni, t[i]) * t[i]
            ni /= np.linalg.norm(ni)
            n_[i] = ni
            b_[i] = np.cross(t[i], ni)
    # domed ends: extra shrinking rings beyond the path ends
    centres, sa, sb = [p], [aa], [bb]
    ring_n, ring_b = [n_], [b_]
    pre = post = None
    steps = np.linspace(0, np.pi / 2, 6)[1:-1]
    if round_ends[0]:
        d = 0.5 * (aa[0] + bb[0])
        pre = (p[0][None] - t[0][None] * d * np.sin(steps)[::-1, None], np.cos(steps)[::-1])
    if round_ends[1]:
        d = 0.5 * (aa[-1] + bb[-1])
        post = (p[-1][None] + t[-1][None] * d * np.sin(steps)[:, None], np.cos(steps))
    if pre is not None:
        centres.insert(0, pre[0])
        sa.insert(0, aa[0] * pre[1])
        sb.insert(0, bb[0] * pre[1])
        ring_n.insert(0, np.repeat(n_[:1], len(steps), 0))
        ring_b.insert(0, np.repeat(b_[:1], len(steps), 0))
    if post is not None:
        centres.append(post[0])
        sa.append(aa[-1] * post[1])
        sb.append(bb[-1] * post[1])
        ring_n.append(np.repeat(n_[-1:], len(steps), 0))
        ring_b.append(np.repeat(b_[-1:], len(steps), 0))
    cen = np.concatenate(centres)
    A, B = np.concatenate(sa), np.concatenate(sb)
    N, Bv = np.concatenate(ring_n), np.concatenate(ring_b)
    ux, uy = _superellipse(sides, exponent)
    rings = (cen[:, None, :] + (A[:, None, None] * ux[None, :, None]) * N[:, None, :]
             + (B[:, None, None] * uy[None, :, None]) * Bv[:, None, :])
    nr = len(cen)
    start_cap = p[0] - t[0] * 0.5 * (aa[0] + bb[0]) if round_ends[0] else cen[0]
    end_cap = p[-1] + t[-1] * 0.5 * (aa[-1] + bb[-1]) if round_ends[1] else cen[-1]
    vertices = np.concatenate([rings.reshape(-1, 3), start_cap[None], end_cap[None]])
    i0, i1 = nr * sides, nr * sides + 1
    j = np.arange(sides)
    j1 = (j + 1) % sides
    faces = []
    for r in range(nr - 1):
        a_, b2 = r * sides + j, r * sides + j1
        c_, d_ = (r + 1) * sides + j1, (r + 1) * sides + j
        faces += [np.stack([a_, b2, c_], 1), np.stack([a_, c_, d_], 1)]
    faces.append(np.stack([np.full(sides, i0), j1, j], 1))
    last = (nr - 1) * sides
    faces.append(np.stack([last + j, last + j1, np.full(sides, i1)], 1))
    faces_a = np.concatenate(faces).astype(np.int64)
    return Part(vertices, _oriented(vertices, faces_a), _labels(label, len(faces_a)))


@functools.lru_cache(maxsize=8)
def _icosphere(subdivisions: int) -> tuple[np.ndarray, np.ndarray]:
    s = trimesh.creation.icosphere(subdivisions=subdivisions, radius=1.0)
    return np.asarray(s.vertices, float), np.asarray(s.faces, np.int64)


def blob(radii: Sequence[float], *, label: str, exponents: tuple[float, float] = (1.0, 1.0),
         center: Sequence[float] = (0.0, 0.0, 0.0), matrix: np.ndarray | None = None,
         subdivisions: int = 3) -> Part:
    """Superellipsoid with half-axes ``radii`` (x, y, z); ``exponents = (e1, e2)``.

    ``e1`` shapes the vertical (z) profile, ``e2`` the horizontal one: 1 is an ellipsoid,
    towards 0 a box with rounded edges, 2 a double cone. Built by pushing an icosphere's
    vertices radially onto the surface, so it is closed and never self-intersects.
    ``matrix`` (4×4) is applied before translating to ``center``.
    """
    d, f = _icosphere(subdivisions)
    a, b, c = (float(x) for x in radii)
    e1, e2 = exponents
    with np.errstate(divide="ignore"):
        g = ((np.abs(d[:, 0] / a) ** (2 / e2) + np.abs(d[:, 1] / b) ** (2 / e2)) ** (e2 / e1)
             + np.abs(d[:, 2] / c) ** (2 / e1))
    v = d * (g ** (-e1 / 2))[:, None]
    part = Part(v, f.copy(), _labels(label, len(f)))
    if matrix is not None:
        part = part.transform(matrix)
    return part.translate(center)


def _signed_area(c: np.ndarray) -> float:
    x, y = c[:, 0], c[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def _inside(point: np.ndarray, c: np.ndarray) -> bool:
    """Even-odd point-in-polygon test of ``point`` (2,) against the closed contour ``c`` (Q, 2)."""
    x, y = point
    x0, y0 = c[:, 0], c[:, 1]
    x1, y1 = np.roll(x0, -1), np.roll(y0, -1)
    crosses = (y0 > y) != (y1 > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        xs = x0 + (y - y0) * (x1 - x0) / (y1 - y0)
    return bool(np.count_nonzero(crosses & (x < xs)) % 2)


def _even_odd_section(m3d, contours: list[np.ndarray]):
    """A manifold3d CrossSection of ``contours`` filled by the even-odd rule.

    manifold3d < 4 takes the fill rule as an argument; 4.x always applies the positive rule,
    so each contour is oriented counter-clockwise at even nesting depth and clockwise at odd
    depth (contours must not cross each other), which makes the two rules agree.
    """
    fill_rule = getattr(m3d, "FillRule", None)
    if fill_rule is not None:
        return m3d.CrossSection(contours, fill_rule.EvenOdd)
    oriented = []
    for i, c in enumerate(contours):
        depth = sum(_inside(c[0], other) for j, other in enumerate(contours) if j != i)
        ccw = _signed_area(c) > 0
        oriented.append(c if ccw == (depth % 2 == 0) else c[::-1].copy())
    return m3d.CrossSection(oriented)


def extrude(contours: Sequence[np.ndarray], height: float, *, label: str,
            top: str | None = None, bottom: str | None = None) -> Part:
    """Outline ``contours`` (each (Q, 2), even-odd filled: holes allowed) extruded z ∈ [0, h].

    The top (+z) and bottom (−z) faces take ``top``/``bottom`` labels where given.
    """
    import manifold3d as m3d

    cs = _even_odd_section(m3d, [np.asarray(c, float) for c in contours])
    mesh = m3d.Manifold.extrude(cs, float(height)).to_mesh64()
    v = np.asarray(mesh.vert_properties, float)[:, :3]
    f = np.asarray(mesh.tri_verts, np.int64)
    part = Part(v, _oriented(v, f), _labels(label, len(f)))
    if top is not None:
        part = part.relabel_where(lambda c, n: n[:, 2] > 0.99, top)
    if bottom is not None:
        part = part.relabel_where(lambda c, n: n[:, 2] < -0.99, bottom)
    return part


def hull(points: np.ndarray, *, label: str) -> Part:
    """Convex hull of ``points`` (Q, 3)."""
    h = trimesh.convex.convex_hull(np.asarray(points, float))
    v, f = np.asarray(h.vertices, float), np.asarray(h.faces, np.int64)
    return Part(v, _oriented(v, f), _labels(label, len(f)))


def box(extents: Sequence[float], *, label: str, center: Sequence[float] = (0, 0, 0),
        matrix: np.ndarray | None = None) -> Part:
    """Axis-aligned box of full ``extents``, optionally rotated by ``matrix``, at ``center``."""
    b = trimesh.creation.box(extents=np.asarray(extents, float))
    part = Part(np.asarray(b.vertices, float), np.asarray(b.faces, np.int64),
                _labels(label, len(b.faces)))
    if matrix is not None:
        part = part.transform(matrix)
    return part.translate(center)


def rounded_box(half: Sequence[float], *, label: str, corner: float, edge: float,
                center: Sequence[float] = (0, 0, 0), n_corner: int = 6, n_edge: int = 4,
                matrix: np.ndarray | None = None) -> Part:
    """Convex box of half-extents ``half`` with plan corners of radius ``corner`` and top and
    bottom edges rounded with radius ``edge`` (hull of rounded-rectangle layers)."""
    hx, hy, hz = (float(v) for v in half)
    edge = min(edge, hz * 0.999, hx * 0.999, hy * 0.999)
    layers = []
    for phi in np.linspace(0.0, 0.5 * np.pi, n_edge + 1):
        inset = edge * (1 - np.cos(phi))
        z = hz - edge + edge * np.sin(phi)
        ring = rounded_rect(hx - inset, hy - inset, max(corner - inset, 1e-4), n_corner)
        for zz in (z, -z):
            layers.append(np.column_stack([ring, np.full(len(ring), zz)]))
    part = hull(np.concatenate(layers), label=label)
    if matrix is not None:
        part = part.transform(matrix)
    return part.translate(center)


def cylinder(radius: float, p0: Sequence[float], p1: Sequence[float], *, label: str,
             sections: int = 32) -> Part:
    """Closed cylinder of ``radius`` from ``p0`` to ``p1``."""
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    return sweep(np.stack([p0, p1]), radius, label=label, sides=sections)


def superellipse_outline(a: float, b: float, exponent: float, n: int = 64,
                         center: Sequence[float] = (0.0, 0.0)) -> np.ndarray:
    """Closed 2-D outline (n, 2), counter-clockwise: |x/a|^p + |y/b|^p = 1."""
    x, y = _superellipse(n, exponent)
    return np.stack([center[0] + a * x, center[1] + b * y], 1)


def rounded_rect(half_x: float, half_y: float, radius: float, n_corner: int = 8,
                 center: Sequence[float] = (0.0, 0.0)) -> np.ndarray:
    """Counter-clockwise outline (4·(n_corner+1), 2) of a rectangle with round corners."""
    radius = min(radius, half_x, half_y) * 0.999
    pts = []
    for cx, cy, a0 in ((1, 1, 0.0), (-1, 1, 0.5 * np.pi), (-1, -1, np.pi), (1, -1, 1.5 * np.pi)):
        t = np.linspace(a0, a0 + 0.5 * np.pi, n_corner + 1)
        ox, oy = cx * (half_x - radius), cy * (half_y - radius)
        pts.append(np.stack([ox + radius * np.cos(t), oy + radius * np.sin(t)], 1))
    out = np.concatenate(pts)
    return out + np.asarray(center, float)


def bezier(ctrl: Sequence[Sequence[float]], n: int) -> np.ndarray:
    """``n`` points (n, d) of the Bézier curve with control points ``ctrl`` (C, d)."""
    from math import comb

    c = np.asarray(ctrl, float)
    deg = len(c) - 1
    t = np.linspace(0.0, 1.0, n)[:, None]
    return sum(comb(deg, i) * t**i * (1 - t) ** (deg - i) * c[i] for i in range(deg + 1))


# ----------------------------------------------------------------------------- union


def assemble(parts: Sequence[Part], part_names: Sequence[str],
             cutters: Sequence[Part] = (), after: Sequence[Part] = ()
             ) -> tuple[trimesh.Trimesh, np.ndarray]:
    """``(∪ parts − ∪ cutters) ∪ after``: a watertight mesh and its face labels.

    Returns ``(mesh, labels)`` with ``labels`` (F,) int64 indices into ``part_names``.
    Faces a cutter leaves behind keep the cutter's label. Raises :class:`MeshError` when a
    part is not a closed manifold or the result is not a watertight volume.
    """
    import manifold3d as m3d

    index = {name: i for i, name in enumerate(part_names)}
    all_labels, pieces, offset = [], [], 0
    for group in (parts, cutters, after):
        mans = []
        for p in group:
            unknown = set(p.labels) - set(index)
            if unknown:
                raise ValueError(f"labels {sorted(unknown)} are not in part_names {tuple(part_names)}")
            nf = len(p.faces)
            mesh = m3d.Mesh64(
                vert_properties=np.ascontiguousarray(p.vertices, np.float64),
                tri_verts=np.ascontiguousarray(p.faces, np.uint64),
                face_id=np.arange(offset, offset + nf, dtype=np.uint64),
            )
            man = m3d.Manifold(mesh)
            if man.status() != m3d.Error.NoError:
                raise MeshError(f"a part labelled {sorted(set(p.labels))} is not a closed "
                                f"manifold ({man.status()}); fix its construction")
            mans.append(man)
            all_labels.append(np.array([index[x] for x in p.labels], np.int64))
            offset += nf
        pieces.append(mans)
    solid = m3d.Manifold.batch_boolean(pieces[0], m3d.OpType.Add)
    if pieces[1]:
        solid = solid - m3d.Manifold.batch_boolean(pieces[1], m3d.OpType.Add)
    if pieces[2]:
        solid = m3d.Manifold.batch_boolean([solid, *pieces[2]], m3d.OpType.Add)
    out = solid.to_mesh64()
    v = np.asarray(out.vert_properties, float)[:, :3]
    f = np.asarray(out.tri_verts, np.int64)
    fid = np.asarray(out.face_id, np.int64)
    labels = np.concatenate(all_labels)[fid]
    # drop vertices no face uses (manifold keeps none, but be safe)
    used = np.unique(f)
    if len(used) != len(v):
        remap = np.full(len(v), -1, np.int64)
        remap[used] = np.arange(len(used))
        v, f = v[used], remap[f]
    mesh = trimesh.Trimesh(v, f, process=False)
    if not (mesh.is_watertight and mesh.is_volume):
        raise MeshError("the union of the parts is not a watertight volume; "
                        "check that every part is closed and the parts overlap")
    return mesh, labels
