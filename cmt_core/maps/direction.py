"""Direction map (docs/maps_file.md): d_i ∈ S², from o_i to the centre of its part p_i.

In the object frame (not a part-local frame), so that the rays of one part meet at its
centre: that is what the robust filter solves for (:mod:`cmt_core.robust_filter`).

Shapes: object points (N, 3) or (B, N, 3), parts (B, N), part centres (B, J, 3) → (B, N, 3).
"""

from __future__ import annotations

import torch
from torch import Tensor

#: below this distance (metres) from its part centre an object point has no direction of
#: its own; it takes its outward normal (the centre of a touching part lies outside)
MIN_DIRECTION_LENGTH = 1e-6


def direction_map(
    object_points: Tensor, parts: Tensor, part_centres: Tensor, object_normals: Tensor | None = None
) -> Tensor:
    """(B, N, 3) unit vectors from each object point to the centre of its part.

    Differentiable w.r.t. the part centres and the object points.
    """
    if part_centres.ndim != 3 or part_centres.shape[-1] != 3:
        raise ValueError(f"part_centres must have shape (B, J, 3), got {tuple(part_centres.shape)}")
    o = object_points if object_points.ndim == 3 else object_points.unsqueeze(0)
    b = max(o.shape[0], parts.shape[0], part_centres.shape[0])
    o = o.expand(b, -1, -1)
    parts = parts.expand(b, -1)
    centres = part_centres.expand(b, -1, -1)
    target = torch.gather(centres, 1, parts.long().unsqueeze(-1).expand(-1, -1, 3))  # (B, N, 3)
    v = target - o
    length = v.norm(dim=-1, keepdim=True)
    short = length < MIN_DIRECTION_LENGTH
    if object_normals is not None:
        fallback = object_normals if object_normals.ndim == 3 else object_normals.unsqueeze(0)
        fallback = fallback.expand(b, -1, -1).to(v.dtype)
    else:
        fallback = torch.zeros_like(v)
        fallback[..., 2] = 1.0
    v = torch.where(short, fallback, v)
    return v / v.norm(dim=-1, keepdim=True).clamp_min(1e-12)
