"""What recovery aims at: transferred maps, re-expressed for the target hand's parts.

Maps made by one hand may name parts another hand lacks (an Inspire finger has no middle
phalanx; a gripper has no little finger). :func:`remap_parts` sends each missing part to
the nearest present part of the same finger (distal → middle → proximal, or the reverse),
and marks points of fingers the hand lacks entirely as unusable for the part terms.
"""

from __future__ import annotations

import torch
from torch import Tensor

from ..maps.object_maps import ObjectMaps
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


class RecoveryTargets:
    """Per-object-point goals of recovery (object frame, metres): the maps to follow, in the
    target hand's parts, and the robust filter's verdict on them.

    ``RecoveryTargets(points, normals, maps, reliable=None, part_centres=None, part_valid=None)``
    with ``maps`` an :class:`~cmt_core.maps.ObjectMaps` whose part map names the target
    hand's parts (−1 = none) and may be absent (contact-only recovery). The older form,
    the contact, part and direction maps as tensors in place of ``maps``, is still read.
    """

    __slots__ = ("points", "normals", "maps", "reliable", "part_centres", "part_valid")

    def __init__(self, points: Tensor, normals: Tensor, maps: ObjectMaps | Tensor, part: Tensor | None = None,
                 direction: Tensor | None = None, reliable: Tensor | None = None, part_centres: Tensor | None = None,
                 part_valid: Tensor | None = None):
        if not isinstance(maps, ObjectMaps):
            maps = ObjectMaps(maps, part, direction)
        elif part is not None or direction is not None:
            raise TypeError("pass the part and direction maps inside the ObjectMaps, not beside it")
        self.points = points  #: (B, N, 3) object points
        self.normals = normals  #: (B, N, 3) outward unit normals
        self.maps = maps  #: the maps of the B grasps, parts in the target hand's
        self.reliable = reliable  #: (B, N) bool, from the robust filter
        self.part_centres = part_centres  #: (B, J, 3) estimated centres Ĵ
        self.part_valid = part_valid  #: (B, J) bool

    @property
    def contact(self) -> Tensor:
        """(B, N) in [0, 1]."""
        return self.maps.contact

    @property
    def part(self) -> Tensor | None:
        """(B, N) int64 parts of the target hand, −1 = none."""
        return self.maps.part

    @property
    def direction(self) -> Tensor | None:
        """(B, N, 3) unit."""
        return self.maps.direction

    @property
    def batch_size(self) -> int:
        return self.points.shape[0]

    def repeat(self, times: int) -> "RecoveryTargets":
        """Each entry repeated ``times`` times consecutively (for restarts)."""

        def rep(x):
            return None if x is None else x.repeat_interleave(times, dim=0)

        return RecoveryTargets(rep(self.points), rep(self.normals), self.maps.repeat_each(times),
                               reliable=rep(self.reliable), part_centres=rep(self.part_centres),
                               part_valid=rep(self.part_valid))


def describe_missing(part_mask: Tensor, used_parts: Tensor) -> list[str]:
    """Names of parts the maps use that the hand lacks (for warnings)."""
    present = part_mask.cpu()
    used = torch.unique(used_parts[used_parts >= 0].cpu())
    return [PART_NAMES[int(j)] for j in used if not present[int(j)]]
