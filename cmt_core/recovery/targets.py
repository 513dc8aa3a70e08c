"""What recovery aims at: transferred maps, re-expressed for the target hand's parts.

Maps made by one hand may name parts another hand lacks (an Inspire finger has no middle
phalanx; a gripper has no little finger). :func:`remap_parts` sends each missing part to
the nearest present part of the same finger (distal → middle → proximal, or the reverse),
and marks points of fingers the hand lacks entirely as unusable for the part terms.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from ..parts import NUM_PARTS, PART_FINGER, PART_NAMES


def part_fallback_table(part_mask: Tensor) -> Tensor:
    """(J,) bool present parts → (J,) int64: the part to use for each part, −1 for none."""
    present = part_mask.cpu().tolist()
    table = []
    for j in range(NUM_PARTS):
        if present[j]:
            table.append(j)
            continue
        if j == 0:
            table.append(-1)
            continue
        finger = PART_FINGER[j]
        chain = [k for k in range(1, NUM_PARTS) if PART_FINGER[k] == finger]  # proximal → distal
        pos = chain.index(j)
        order = sorted(chain, key=lambda k: (abs(chain.index(k) - pos), -chain.index(k)))
        table.append(next((k for k in order if present[k]), -1))
    return torch.tensor(table, dtype=torch.long, device=part_mask.device)


def remap_parts(part: Tensor, part_mask: Tensor) -> Tensor:
    """(…, N) part labels → labels of parts the hand has, −1 where none fits."""
    table = part_fallback_table(part_mask)
    return table[part.clamp(0, NUM_PARTS - 1)]


@dataclass
class RecoveryTargets:
    """Per-object-point goals of recovery (object frame, metres).

    ``part`` and ``direction`` may be None (contact-only recovery).
    """

    points: Tensor  #: (B, N, 3) object points
    normals: Tensor  #: (B, N, 3) outward unit normals
    contact: Tensor  #: (B, N) in [0, 1]
    part: Tensor | None = None  #: (B, N) int64 parts of the target hand, −1 = none
    direction: Tensor | None = None  #: (B, N, 3) unit
    reliable: Tensor | None = None  #: (B, N) bool, from the robust filter
    part_centres: Tensor | None = None  #: (B, J, 3) estimated centres Ĵ
    part_valid: Tensor | None = None  #: (B, J) bool

    @property
    def batch_size(self) -> int:
        return self.points.shape[0]

    def repeat(self, times: int) -> "RecoveryTargets":
        """Each entry repeated ``times`` times consecutively (for restarts)."""

        def rep(x):
            return None if x is None else x.repeat_interleave(times, dim=0)

        return RecoveryTargets(*(rep(getattr(self, f)) for f in self.__dataclass_fields__))


def describe_missing(part_mask: Tensor, used_parts: Tensor) -> list[str]:
    """Names of parts the maps use that the hand lacks (for warnings)."""
    present = part_mask.cpu()
    used = torch.unique(used_parts[used_parts >= 0].cpu())
    return [PART_NAMES[int(j)] for j in used if not present[int(j)]]
