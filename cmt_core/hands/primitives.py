"""Collision primitives of articulated hands: analytic signed distances and surface samples.

A primitive lives in its link's frame at ``origin`` (4, 4). Kinds and sizes (metres):

- ``box``: ``size = (x, y, z)`` full edge lengths, centred at the origin;
- ``sphere``: ``radius``;
- ``cylinder``: ``radius`` and ``length`` along the local z axis, centred;
- ``capsule``: ``radius`` and ``length`` of the straight segment along local z, centred
  (total extent ``length + 2 * radius``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, Sequence

import numpy as np
import torch
from torch import Tensor

PrimitiveKind = Literal["box", "sphere", "cylinder", "capsule"]
KIND_CODES: dict[str, int] = {"box": 0, "sphere": 1, "cylinder": 2, "capsule": 3}


@dataclass(frozen=True)
class Primitive:
    """One collision primitive attached to a link."""

    link: str
    kind: PrimitiveKind
    #: box: full edge lengths (x, y, z); sphere: (r, 0, 0); cylinder/capsule: (r, length, 0)
    dims: tuple[float, float, float]
    #: (4, 4) pose in the link frame, row-major nested tuples
    origin: tuple[tuple[float, ...], ...] = ((1, 0, 0, 0), (0, 1, 0, 0), (0, 0, 1, 0), (0, 0, 0, 1))

    def __post_init__(self):
        if self.kind not in KIND_CODES:
            raise ValueError(f"unknown primitive kind {self.kind!r}; use one of {list(KIND_CODES)}")
        if any(d < 0 for d in self.dims) or not any(d > 0 for d in self.dims):
            raise ValueError(f"primitive on link {self.link!r} has invalid dims {self.dims}")

    @property
    def area(self) -> float:
        a, b, c = self.dims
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


#: distance function of each kind code: (M', 1, 3) dims, (..., M', N, 3) points → (..., M', N)
_KIND_DISTANCE = {KIND_CODES["box"]: _box, KIND_CODES["sphere"]: _sphere,
                  KIND_CODES["cylinder"]: _cylinder, KIND_CODES["capsule"]: _capsule}


def local_signed_distance(kinds: Tensor, dims: Tensor, p: Tensor) -> Tensor:
    """Signed distance of local points to primitives.

    kinds: (M,) int codes (:data:`KIND_CODES`); dims: (M, 3); p: (..., M, N, 3) points
    expressed in each primitive's frame. Returns (..., M, N). With many points per
    primitive each kind's formula runs on its own primitives only, which costs less than
    all four formulas everywhere.
    """
    d = dims[:, None, :]  # (M, 1, 3)
    if p.shape[-2] < 16:
        # few points per primitive (one per (primitive, point) pair, say): every formula
        # everywhere and a choice per primitive costs less than grouping the primitives
        k = kinds[:, None]
        out = torch.where(k == KIND_CODES["box"], _box(d, p), _sphere(d, p))
        out = torch.where(k == KIND_CODES["cylinder"], _cylinder(d, p), out)
        return torch.where(k == KIND_CODES["capsule"], _capsule(d, p), out)
    present = torch.unique(kinds).tolist()
    if len(present) == 1:
        return _KIND_DISTANCE[int(present[0])](d, p)
    parts, order = [], []
    for code in present:
        idx = torch.nonzero(kinds == code).flatten()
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
    if prim.kind == "sphere":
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


def primitives_to_tensors(prims: Sequence[Primitive], link_index: dict[str, int]) -> dict[str, Tensor]:
    """Stack primitives into tensors: kinds (M,), dims (M, 3), origins (M, 4, 4), links (M,)."""
    return {
        "kinds": torch.tensor([KIND_CODES[p.kind] for p in prims], dtype=torch.long),
        "dims": torch.tensor([p.dims for p in prims], dtype=torch.float64),
        "origins": torch.tensor(np.stack([p.origin_matrix() for p in prims]), dtype=torch.float64),
        "links": torch.tensor([link_index[p.link] for p in prims], dtype=torch.long),
    }
