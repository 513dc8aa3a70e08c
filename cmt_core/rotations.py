"""Rotation representations used across cmt (all batched, differentiable, torch).

Shapes: ``(..., 3, 3)`` matrices, ``(..., 6)`` continuous 6D (first two columns of the
matrix, Zhou et al. 2019), ``(..., 4)`` quaternions in ``wxyz`` order, ``(..., 3)`` axis-angle.
"""

from __future__ import annotations

import torch
from torch import Tensor


def rot6d_to_matrix(r6: Tensor) -> Tensor:
    """(..., 6) → (..., 3, 3) by Gram–Schmidt on the two stored columns."""
    a1, a2 = r6[..., 0:3], r6[..., 3:6]
    b1 = torch.nn.functional.normalize(a1, dim=-1)
    b2 = a2 - (b1 * a2).sum(-1, keepdim=True) * b1
    b2 = torch.nn.functional.normalize(b2, dim=-1)
    b3 = torch.cross(b1, b2, dim=-1)
    return torch.stack([b1, b2, b3], dim=-1)


def matrix_to_rot6d(m: Tensor) -> Tensor:
    """(..., 3, 3) → (..., 6): the first two columns, concatenated."""
    return torch.cat([m[..., :, 0], m[..., :, 1]], dim=-1)


def quaternion_to_matrix(q: Tensor) -> Tensor:
    """(..., 4) wxyz quaternion (normalised here) → (..., 3, 3)."""
    q = torch.nn.functional.normalize(q, dim=-1)
    w, x, y, z = q.unbind(-1)
    m = torch.stack(
        [
            1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
            2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
            2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
        ],
        dim=-1,
    )
    return m.reshape(q.shape[:-1] + (3, 3))


def matrix_to_quaternion(m: Tensor) -> Tensor:
    """(..., 3, 3) → (..., 4) wxyz with w ≥ 0 (numerically stable branch selection)."""
    m00, m11, m22 = m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]
    trace = m00 + m11 + m22
    candidates = torch.stack(
        [
            torch.stack([1 + trace, m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]], -1),
            torch.stack([m[..., 2, 1] - m[..., 1, 2], 1 + m00 - m11 - m22, m[..., 0, 1] + m[..., 1, 0], m[..., 0, 2] + m[..., 2, 0]], -1),
            torch.stack([m[..., 0, 2] - m[..., 2, 0], m[..., 0, 1] + m[..., 1, 0], 1 - m00 + m11 - m22, m[..., 1, 2] + m[..., 2, 1]], -1),
            torch.stack([m[..., 1, 0] - m[..., 0, 1], m[..., 0, 2] + m[..., 2, 0], m[..., 1, 2] + m[..., 2, 1], 1 - m00 - m11 + m22], -1),
        ],
        dim=-2,
    )  # (..., 4 choices, 4)
    diag = torch.stack([trace, m00, m11, m22], dim=-1)
    best = diag.argmax(dim=-1, keepdim=True)
    q = torch.gather(candidates, -2, best[..., None].expand(best.shape + (4,))).squeeze(-2)
    q = torch.nn.functional.normalize(q, dim=-1)
    return torch.where(q[..., :1] < 0, -q, q)


#: (3, 9): a 3-vector times this is its cross-product matrix, row-major
#: [[0, −z, y], [z, 0, −x], [−y, x, 0]]
_SKEW = torch.zeros(3, 9)
_SKEW[2, 1], _SKEW[1, 2], _SKEW[2, 3], _SKEW[0, 5], _SKEW[1, 6], _SKEW[0, 7] = -1, 1, 1, -1, -1, 1


def axis_angle_to_matrix(aa: Tensor) -> Tensor:
    """(..., 3) axis-angle (Rodrigues) → (..., 3, 3); smooth at zero angle.

    R = cos θ·I + sin θ·[a]× + (1 − cos θ)·a aᵀ for the unit axis a; below 1e-6 rad the
    first-order expansion I + [θa]× keeps gradients finite.
    """
    angle = aa.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    axis = aa / angle
    skew = _SKEW.to(aa.device, aa.dtype)
    shape = aa.shape[:-1] + (3, 3)
    s = torch.sin(angle)[..., None]
    c = torch.cos(angle)[..., None]
    eye = torch.eye(3, dtype=aa.dtype, device=aa.device)
    full = torch.addcmul(c * eye + s * (axis @ skew).view(shape), (1 - c) * axis[..., :, None], axis[..., None, :])
    approx = eye + (aa @ skew).view(shape)
    return torch.where(angle[..., None] < 1e-6, approx, full)


def random_rotation_matrix(n: int, generator: torch.Generator | None = None, dtype=torch.float32) -> Tensor:
    """(n, 3, 3) rotations uniform on SO(3) (normalised Gaussian quaternions)."""
    q = torch.randn(n, 4, generator=generator, dtype=dtype)
    return quaternion_to_matrix(q)


def kabsch(source: Tensor, target: Tensor, weights: Tensor | None = None) -> tuple[Tensor, Tensor]:
    """Rigid fit ``R @ source + t ≈ target``.

    source, target: (..., M, 3); weights: (..., M) or None. Returns R (..., 3, 3), t (..., 3).
    """
    if weights is None:
        weights = torch.ones(source.shape[:-1], dtype=source.dtype, device=source.device)
    w = weights / weights.sum(-1, keepdim=True).clamp_min(1e-12)
    mu_s = (w[..., None] * source).sum(-2)
    mu_t = (w[..., None] * target).sum(-2)
    s = source - mu_s[..., None, :]
    t = target - mu_t[..., None, :]
    cov = (w[..., None] * t).transpose(-1, -2) @ s  # (..., 3, 3)
    u, _, vh = torch.linalg.svd(cov)
    det = torch.det(u @ vh)
    d = torch.ones_like(u[..., 0])
    d[..., 2] = torch.sign(det) + (det == 0).to(det.dtype)
    rot = u @ torch.diag_embed(d) @ vh
    trans = mu_t - (rot @ mu_s[..., None])[..., 0]
    return rot, trans


def frame_from_axes(normal: Tensor, finger: Tensor) -> Tensor:
    """(B, 3) palm normal n and finger direction f → (B, 3, 3) rotation with columns f, n, n × f
    (f made orthogonal to n first): the frame a palm faces and points its fingers in."""
    n = torch.nn.functional.normalize(normal, dim=-1)
    f = finger - (finger * n).sum(-1, keepdim=True) * n
    f = torch.nn.functional.normalize(f, dim=-1)
    s = torch.cross(n, f, dim=-1)
    return torch.stack([f, n, s], dim=-1)
