"""The 16 canonical hand parts, in MANO joint order.

Every hand plugin labels each surface sample point with one of these ids. A hand may lack
parts (the Inspire hand has two phalanges per finger); code that consumes part labels must
mask missing parts and never assume all 16 exist.
"""

from __future__ import annotations

NUM_PARTS = 16  #: J, the number of canonical parts

PART_NAMES: tuple[str, ...] = (
    "palm",
    "index_proximal",
    "index_middle",
    "index_distal",
    "middle_proximal",
    "middle_middle",
    "middle_distal",
    "little_proximal",
    "little_middle",
    "little_distal",
    "ring_proximal",
    "ring_middle",
    "ring_distal",
    "thumb_proximal",
    "thumb_middle",
    "thumb_distal",
)

PART_IDS: dict[str, int] = {name: i for i, name in enumerate(PART_NAMES)}

#: Distal part of each finger, the part whose tip is a fingertip.
DISTAL_PARTS: dict[str, int] = {
    "index": 3,
    "middle": 6,
    "little": 9,
    "ring": 12,
    "thumb": 15,
}

#: Finger of each non-palm part.
PART_FINGER: dict[int, str] = {
    pid: name.split("_")[0] for pid, name in enumerate(PART_NAMES) if name != "palm"
}


def part_id(value: int | str) -> int:
    """Canonical part id from an id or a name; raises ``ValueError`` for anything else."""
    if isinstance(value, bool):
        raise ValueError(f"part must be an id in [0, {NUM_PARTS}) or a name, got {value!r}")
    if isinstance(value, int):
        if 0 <= value < NUM_PARTS:
            return value
        raise ValueError(f"part id {value} is outside [0, {NUM_PARTS})")
    if isinstance(value, str):
        key = value.strip().lower().replace(" ", "_").replace("-", "_")
        if key in PART_IDS:
            return PART_IDS[key]
        raise ValueError(f"unknown part name {value!r}; known parts: {', '.join(PART_NAMES)}")
    raise ValueError(f"part must be an id in [0, {NUM_PARTS}) or a name, got {value!r}")
