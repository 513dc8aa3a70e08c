"""Frame alignment of a target object to the template's frame.

The transfer model reads the template and the target in one frame: up along +z, the
category's parts where the template has them (a mug's handle towards +x), the bounding box
centred. A scan or a downloaded mesh comes in whatever frame its file uses.
:func:`estimate_alignment` finds the rigid transform that carries the target into the
template's frame:

1. both clouds are centred on their centroids, the target scaled to the template's RMS
   radius (scale only for the fit: the object keeps its size);
2. candidate rotations: each of 12 up axes (the file's ±x, ±y, ±z and the target's signed
   principal axes) turned onto +z, times ``yaw_steps`` turns about +z; each scored by the
   symmetric chamfer distance to the template;
3. the best ``refine`` candidates are refined by point-to-point ICP (rotation and
   translation, Kabsch steps), and the one with the lowest chamfer wins;
4. the rotated target is shifted so that its bounding-box centre sits on the template's.

The identity (the file's own frame) is kept when it fits within ``keep_identity`` of the
best candidate, so objects already in the canonical frame are left exactly as they are.
Shape symmetries stay ambiguous: any yaw fits a bottle equally, and a half turn about a
knife's long axis barely changes its chamfer distance.
The fit residual is the chamfer RMS distance (metres) after alignment, and
``relative_residual`` divides it by the template's RMS radius: above
:data:`POOR_FIT_RELATIVE` the shapes hardly match and the alignment is a guess.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from ..errors import CmtError
from ..rotations import kabsch, matrix_to_rot6d, rot6d_to_matrix

#: above this relative chamfer residual the fit is reported as poor: above what instances
#: of one category and a scan of a real mug reach against a template (docs/performance.md)
POOR_FIT_RELATIVE = 0.3
FIT_POINTS = 512  #: points of each cloud used for the fit


class AlignmentError(CmtError):
    """A user-given alignment that cannot be used (not a 4x4 rigid transform)."""


@dataclass(frozen=True)
class Alignment:
    """A rigid transform from the target's own frame into the template's frame."""

    matrix: np.ndarray  #: (4, 4) float64: p_template = R p_target + t
    residual_m: float  #: chamfer RMS distance to the template after alignment, metres
    relative_residual: float  #: residual_m over the template's RMS radius
    method: str  #: "auto", "identity", "none" or "given"

    @property
    def is_identity(self) -> bool:
        return bool(np.allclose(self.matrix, np.eye(4), atol=1e-9))

    @property
    def poor(self) -> bool:
        return self.relative_residual > POOR_FIT_RELATIVE

    @property
    def inverse(self) -> np.ndarray:
        return invert_rigid(self.matrix)

    def to_dict(self) -> dict:
        return {
            "method": self.method,
            "matrix": [[round(float(v), 9) for v in row] for row in self.matrix],
            "residual_m": round(self.residual_m, 6),
            "relative_residual": round(self.relative_residual, 4),
        }


def invert_rigid(matrix: np.ndarray) -> np.ndarray:
    """Inverse of a (4, 4) rigid transform."""
    out = np.eye(4)
    r = matrix[:3, :3]
    out[:3, :3] = r.T
    out[:3, 3] = -r.T @ matrix[:3, 3]
    return out


def check_rigid(matrix, what: str = "the alignment") -> np.ndarray:
    """``matrix`` as a (4, 4) float64 rigid transform (rotation + translation), or AlignmentError."""
    m = np.asarray(matrix, dtype=np.float64)
    if m.shape != (4, 4):
        raise AlignmentError(f"{what} must be a 4x4 matrix, got shape {m.shape}")
    if not np.all(np.isfinite(m)):
        raise AlignmentError(f"{what} holds NaN or infinite values")
    r = m[:3, :3]
    if not np.allclose(r @ r.T, np.eye(3), atol=1e-4) or np.linalg.det(r) < 0.999 or \
            not np.allclose(m[3], [0, 0, 0, 1], atol=1e-9):
        raise AlignmentError(
            f"{what} is not a rigid transform (its 3x3 block must be a rotation, det +1, and its last row "
            "0 0 0 1); scale the object with --scale instead"
        )
    return m


def load_alignment_file(path) -> np.ndarray:
    """A 4x4 rigid transform from a text file (16 numbers: 4 rows of 4) or a .npy file."""
    from pathlib import Path

    path = Path(path)
    if not path.is_file():
        raise AlignmentError(f"alignment file {path} does not exist; give a 4x4 matrix file, 'auto' or 'none'")
    try:
        m = np.load(path) if path.suffix.lower() == ".npy" else np.loadtxt(path, delimiter=None, ndmin=2)
    except Exception as exc:  # numpy raises several types for bad text
        raise AlignmentError(f"alignment file {path} could not be read as a 4x4 matrix ({exc})") from None
    return check_rigid(m, f"the alignment in {path}")


def _subsample(points: Tensor, n: int, seed: int) -> Tensor:
    if points.shape[0] <= n:
        return points
    gen = torch.Generator().manual_seed(seed)
    return points[torch.randperm(points.shape[0], generator=gen)[:n]]


def _chamfer(a: Tensor, b: Tensor) -> Tensor:
    """(C,) mean squared symmetric nearest-neighbour distance between clouds a (C, P, 3) and b (P', 3)."""
    d = torch.cdist(a, b[None].expand(a.shape[0], -1, -1))
    return 0.5 * (d.min(2).values.square().mean(1) + d.min(1).values.square().mean(1))


def _turn_onto_z(u: np.ndarray) -> np.ndarray:
    """A rotation taking unit vector ``u`` onto +z (the shortest one)."""
    z = np.array([0.0, 0.0, 1.0])
    c = float(u @ z)
    if c > 1 - 1e-9:
        return np.eye(3)
    if c < -1 + 1e-9:
        return np.diag([1.0, -1.0, -1.0])  # half turn about x
    v = np.cross(u, z)
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx / (1 + c)


def _yaw(theta: float) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _candidates(target_centred: np.ndarray, yaw_steps: int) -> np.ndarray:
    """(C, 3, 3) candidate rotations: 12 up axes onto +z, times ``yaw_steps`` yaws."""
    _, _, axes = np.linalg.svd(target_centred, full_matrices=False)
    ups = [s * e for e in np.eye(3) for s in (1.0, -1.0)] + [s * a for a in axes for s in (1.0, -1.0)]
    yaws = [_yaw(2 * math.pi * k / yaw_steps) for k in range(yaw_steps)]
    return np.stack([y @ _turn_onto_z(u / np.linalg.norm(u)) for u in ups for y in yaws])


def icp(
    src: Tensor, dst: Tensor, rotation: Tensor | None = None, iterations: int = 20, *,
    symmetric: bool = True, translation: bool = True, tolerance: float = 0.0,
) -> tuple[Tensor, Tensor]:
    """Point-to-point ICP: rotation R and translation t with R src + t ≈ dst, clouds (P, 3), (Q, 3).

    Starts from ``rotation`` (default the identity) and no translation. Each round pairs every
    moved source point with its nearest target point (and, when ``symmetric``, every target
    point with its nearest source point) and refits the pairs by
    :func:`~cmt_core.rotations.kabsch`; without ``translation`` the fitted translation is
    dropped every round (clouds already centred on each other turn about the origin). It
    stops after ``iterations`` rounds, or earlier once no entry of the rotation changes by
    more than ``tolerance`` (when positive).
    """
    r = torch.eye(3, dtype=src.dtype) if rotation is None else rotation
    t = torch.zeros(3, dtype=src.dtype)
    for _ in range(iterations):
        d = torch.cdist(src @ r.T + t, dst)
        fwd = dst[d.argmin(1)]  # each source point's nearest target point
        if symmetric:
            bwd = d.argmin(0)  # each target point's nearest source point
            r_new, t_new = kabsch(torch.cat([src, src[bwd]]), torch.cat([fwd, dst]))
        else:
            r_new, t_new = kabsch(src, fwd)
        if not translation:
            t_new = torch.zeros_like(t_new)
        if tolerance > 0 and bool(((r_new - r).abs() <= tolerance).all()):
            break
        r, t = r_new, t_new
    return r, t


def _bbox_centre(points: np.ndarray) -> np.ndarray:
    return 0.5 * (points.min(0) + points.max(0))


def estimate_alignment(
    template_points,
    target_points,
    *,
    yaw_steps: int = 24,
    refine: int = 4,
    icp_iters: int = 20,
    keep_identity: float = 0.1,
    seed: int = 0,
) -> Alignment:
    """The rigid transform carrying ``target_points`` (M, 3) into the frame of ``template_points`` (N, 3).

    ``keep_identity``: the file's own frame is kept when its chamfer distance is within this
    fraction of the best candidate's. Both clouds in metres; a few hundred points each suffice.
    """
    tmpl = torch.as_tensor(np.asarray(template_points, dtype=np.float32))
    tgt = torch.as_tensor(np.asarray(target_points, dtype=np.float32))
    tmpl_fit = _subsample(tmpl, FIT_POINTS, seed)
    tgt_fit = _subsample(tgt, FIT_POINTS, seed + 1)
    c_tmpl, c_tgt = tmpl_fit.mean(0), tgt_fit.mean(0)
    rms_tmpl = float((tmpl_fit - c_tmpl).norm(dim=1).square().mean().sqrt())
    rms_tgt = float((tgt_fit - c_tgt).norm(dim=1).square().mean().sqrt())
    if rms_tmpl <= 0 or rms_tgt <= 0:
        raise AlignmentError("cannot align a degenerate cloud (all points at one place)")
    scale = rms_tmpl / rms_tgt
    a = (tgt_fit - c_tgt) * scale  # target, centred, at the template's size
    b = tmpl_fit - c_tmpl

    rots = torch.as_tensor(_candidates(a.numpy().astype(np.float64), yaw_steps), dtype=torch.float32)
    scores = torch.cat([_chamfer(a @ rots[i:i + 48].transpose(1, 2), b) for i in range(0, len(rots), 48)])
    best = None
    for i in scores.argsort()[:refine].tolist():
        r, t = icp(a, b, rots[i], icp_iters)
        s = float(_chamfer((a @ r.T + t)[None], b)[0])
        if best is None or s < best[0]:
            best = (s, r)

    def placed(rotation: np.ndarray) -> np.ndarray:
        """(4, 4): rotate about the origin, then put the bounding-box centre on the template's."""
        m = np.eye(4)
        m[:3, :3] = rotation
        moved = tgt.numpy().astype(np.float64) @ rotation.T
        m[:3, 3] = _bbox_centre(tmpl.numpy().astype(np.float64)) - _bbox_centre(moved)
        return m

    def fit(m: np.ndarray) -> float:
        """Chamfer RMS (metres) of the target moved by ``m`` against the template."""
        moved = tgt_fit @ torch.as_tensor(m[:3, :3], dtype=torch.float32).T + torch.as_tensor(m[:3, 3], dtype=torch.float32)
        return float(_chamfer(moved[None], tmpl_fit)[0].sqrt())

    matrix = placed(best[1].double().numpy())
    residual = fit(matrix)
    identity_residual = fit(np.eye(4))
    method = "auto"
    if identity_residual <= residual * (1 + keep_identity):
        matrix, residual, method = np.eye(4), identity_residual, "identity"
    return Alignment(matrix=matrix, residual_m=residual, relative_residual=residual / rms_tmpl, method=method)


def fit_of(template_points, target_points, matrix, method: str) -> Alignment:
    """An :class:`Alignment` for a given ``matrix``, with its chamfer residual measured."""
    tmpl = _subsample(torch.as_tensor(np.asarray(template_points, dtype=np.float64)), FIT_POINTS, 0)
    tgt = _subsample(torch.as_tensor(np.asarray(target_points, dtype=np.float64)), FIT_POINTS, 1)
    m = check_rigid(matrix)
    moved = tgt @ torch.as_tensor(m[:3, :3]).T + torch.as_tensor(m[:3, 3])
    residual = float(_chamfer(moved[None], tmpl)[0].sqrt())
    rms = float((tmpl - tmpl.mean(0)).norm(dim=1).square().mean().sqrt())
    return Alignment(matrix=m, residual_m=residual, relative_residual=residual / max(rms, 1e-12), method=method)


def transform_poses(poses: Tensor, matrix: np.ndarray) -> Tensor:
    """Hand poses (B, 9 + D) moved by the rigid ``matrix`` (4, 4): root rotation and translation."""
    m = torch.as_tensor(matrix, dtype=poses.dtype, device=poses.device)
    r, t = m[:3, :3], m[:3, 3]
    out = poses.clone()
    out[:, 0:3] = poses[:, 0:3] @ r.T + t
    out[:, 3:9] = matrix_to_rot6d(r @ rot6d_to_matrix(poses[:, 3:9]))
    return out


__all__ = (
    "Alignment",
    "AlignmentError",
    "POOR_FIT_RELATIVE",
    "check_rigid",
    "estimate_alignment",
    "fit_of",
    "icp",
    "invert_rigid",
    "load_alignment_file",
    "transform_poses",
)
