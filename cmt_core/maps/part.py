"""Part map (docs/maps_file.md): p_i ∈ {0..15}, the canonical part of the hand point nearest o_i.

"Nearest" is by the same aligned distance as the contact map (one argmin serves both):
a point on the far side of a thin object then takes the part of the finger that actually
faces it, not of the one touching the other side, and the part map agrees with the contact
map about *which* hand point explains each contact. (Plain Euclidean distance picks the
same point wherever the contact map is ≈1, because there D ≈ ‖h − o‖.)

Shapes: nearest (B, N) int64 hand-point indices, hand parts (P,) int64 → (B, N) int64.
"""

from __future__ import annotations

import torch
from torch import Tensor

from ..parts import NUM_PARTS


def part_map(nearest: Tensor, hand_parts: Tensor) -> Tensor:
    """(B, N) canonical part id of each object point's nearest hand point."""
    hand_parts = hand_parts.to(nearest.device)
    if hand_parts.ndim != 1:
        raise ValueError(f"hand_parts must have shape (P,), got {tuple(hand_parts.shape)}")
    if hand_parts.numel() and (hand_parts.min() < 0 or hand_parts.max() >= NUM_PARTS):
        lo, hi = int(hand_parts.min()), int(hand_parts.max())
        raise ValueError(f"hand part labels must be in [0, {NUM_PARTS}), got [{lo}, {hi}]")
    return hand_parts.long()[nearest]


def part_one_hot(parts: Tensor, dtype: torch.dtype = torch.float32) -> Tensor:
    """(..., ) part ids → (..., J=16) one-hot, the model's input/output encoding."""
    return torch.nn.functional.one_hot(parts.long(), NUM_PARTS).to(dtype)


def part_centroids(hand_points: Tensor, hand_parts: Tensor) -> tuple[Tensor, Tensor]:
    """Centroid of each part's surface points: (B, P, 3), (P,) → centres (B, J, 3), mask (J,).

    Parts without points get zeros and ``False`` in the mask. Differentiable in the points.
    """
    h = hand_points if hand_points.ndim == 3 else hand_points.unsqueeze(0)
    parts = hand_parts.to(h.device).long()
    onehot = part_one_hot(parts, h.dtype)  # (P, J)
    counts = onehot.sum(0)  # (J,)
    centres = torch.einsum("pj,bpk->bjk", onehot, h) / counts.clamp_min(1).view(1, -1, 1)
    return centres, counts > 0
