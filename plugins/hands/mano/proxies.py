"""Collision proxies of the official MANO mesh: primitives fitted to each part's vertices.

A mesh has no cheap differentiable signed distance, so penetration uses one primitive per
part, fitted once to that part's vertices in the rest (shaped, unposed) mesh and then moved
rigidly with the part's joint transform (pose blend shapes are ignored by the proxies):

- the palm (part 0): a box in the palm frame (finger direction, palm normal, their cross
  product, from the rest joints); initial extents at the 1st-99th percentiles of the
  vertices;
- every finger and thumb part: a capsule, initialised along the vertices' first principal
  axis (radius = median distance from the axis; a distal part's tip end pulled in by the
  radius so the cap ends at the fingertip).

Each primitive is then refined by least squares (``scipy.optimize.least_squares``) on the
signed distance of its part's vertices: capsule end points and radius; box centre
and extents. Open tube ends (at joints) have no vertices to fit, so a weak pull keeps the end
points at their initial positions (which reach to the part's extent, closing the joints). Parts with fewer than 8 vertices get a sphere.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares

from cmt_core.hands.primitives import Primitive, frame_z_along, primitive_origin

from .skeleton import FINGER_JOINTS, MANO_JOINT_NAMES, palm_normal

_DISTAL = {chain[2] for chain in FINGER_JOINTS.values()}
REFINE_EVALS = 200  #: residual evaluations per primitive (scipy least_squares)
#: weight (a tenth of one vertex's) pulling capsule end points to their PCA initialisation:
#: open tube ends have no surface to fit, and without it they could grow without bound
ANCHOR_WEIGHT = 0.1


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N, 3) points, segment a-b → (N,) distances."""
    ab = b - a
    t = np.clip((p - a) @ ab / max(float(ab @ ab), 1e-18), 0.0, 1.0)
    return np.linalg.norm(p - (a + t[:, None] * ab), axis=1)


def _fit_capsule(pts: np.ndarray, joint: np.ndarray, distal: bool) -> tuple[np.ndarray, np.ndarray, float]:
    """Capsule end points (proximal, distal) and radius fitted to surface points."""
    c = pts.mean(axis=0)
    _, _, vt = np.linalg.svd(pts - c, full_matrices=False)
    axis = vt[0] if vt[0] @ (c - joint) >= 0 else -vt[0]  # points away from the joint
    t = (pts - c) @ axis
    radial = np.linalg.norm((pts - c) - t[:, None] * axis, axis=1)
    r0 = max(float(np.median(radial)), 1e-3)
    t_lo, t_hi = float(np.percentile(t, 1)), float(np.percentile(t, 99))
    if distal:
        t_hi = max(t_hi - r0, t_lo)
    x0 = np.concatenate([c + axis * t_lo, c + axis * t_hi, [r0]])
    def residual(x):  # surface misfit, plus a weak pull to x0 that pins the free open ends
        return np.concatenate([_segment_distance(pts, x[:3], x[3:6]) - x[6], ANCHOR_WEIGHT * (x[:6] - x0[:6])])

    x = least_squares(residual, x0, max_nfev=REFINE_EVALS).x
    return x[:3], x[3:6], max(float(x[6]), 1e-3)


def _fit_box(pts: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Centre and full extents of a box with axes R (columns) fitted to surface points."""
    local = pts @ R
    lo, hi = np.percentile(local, 1, axis=0), np.percentile(local, 99, axis=0)

    def residual(x):
        q = np.abs(local - x[:3]) - np.abs(x[3:])
        return np.linalg.norm(np.maximum(q, 0), axis=1) + np.minimum(q.max(axis=1), 0)

    x0 = np.concatenate([(lo + hi) / 2, np.maximum((hi - lo) / 2, 5e-4)])
    x = least_squares(residual, x0, max_nfev=REFINE_EVALS).x
    return R @ x[:3], 2 * np.abs(x[3:])


def fit_part_proxies(vertices: np.ndarray, parts: np.ndarray, joints: np.ndarray) -> list[Primitive]:
    """Primitives (link = MANO joint name) in each joint's rest frame ``[I | J_j]``.

    vertices: (V, 3) rest mesh; parts: (V,) part of each vertex; joints: (16, 3) rest joints.
    """
    vertices = np.asarray(vertices, np.float64)
    joints = np.asarray(joints, np.float64)
    prims: list[Primitive] = []
    for j in range(16):
        pts = vertices[parts == j]
        link = MANO_JOINT_NAMES[j]
        if len(pts) == 0:
            continue
        if len(pts) < 8:
            c = pts.mean(axis=0)
            r = max(float(np.linalg.norm(pts - c, axis=1).max()), 1e-3)
            prims.append(Primitive(link, "sphere", (r, 0.0, 0.0), primitive_origin(np.eye(3), c - joints[j])))
        elif j == 0:
            n = palm_normal(joints)
            f = joints[4] - joints[0]
            f = f - n * (f @ n)
            f /= np.linalg.norm(f)
            R = np.stack([f, n, np.cross(f, n)], axis=1)
            centre, size = _fit_box(pts, R)
            prims.append(Primitive(link, "box", tuple(float(v) for v in np.maximum(size, 1e-3)), primitive_origin(R, centre - joints[j])))
        else:
            a, b, r = _fit_capsule(pts, joints[j], j in _DISTAL)
            d = b - a
            length = float(np.linalg.norm(d))
            R = frame_z_along(d if length > 1e-9 else pts.mean(0) - joints[j])
            prims.append(Primitive(link, "capsule", (r, length, 0.0), primitive_origin(R, (a + b) / 2 - joints[j])))
    return prims
