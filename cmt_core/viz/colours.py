"""Colours of the pictures: the 16-part palette and the contact / direction colourings.

Every function takes and returns numpy arrays; RGB values are floats in [0, 1].
"""

from __future__ import annotations

import numpy as np

from ..parts import NUM_PARTS, PART_NAMES

#: colormap of the contact map (perceptually uniform, colour-blind safe)
CONTACT_CMAP = "viridis"
#: contact at and above which a point counts as touched: part / direction colours are at
#: full strength from here and fade to :data:`BACKGROUND` below (c = 0.5 ⇔ D ≈ 8 mm)
CONTACT_SHOWN = 0.5
#: colour of untouched object points
BACKGROUND = np.array([0.84, 0.84, 0.85])
#: colour of object points in a grasp picture without a contact map
OBJECT_GREY = np.array([0.72, 0.72, 0.74])


def _hex(code: str) -> tuple[float, float, float]:
    return tuple(int(code[i:i + 2], 16) / 255.0 for i in (1, 3, 5))


#: (J=16, 3) one colour per canonical part: a hue per finger (index blue, middle green,
#: little purple, ring orange, thumb red), light → dark from proximal to distal; palm brown
PART_COLOURS = np.array([_hex(c) for c in (
    "#8c6d31",                          # palm
    "#9ecae1", "#4292c6", "#08519c",    # index proximal, middle, distal
    "#a1d99b", "#41ab5d", "#006d2c",    # middle
    "#bcbddc", "#807dba", "#54278f",    # little
    "#fdae6b", "#f16913", "#a63603",    # ring
    "#fc9272", "#ef3b2c", "#99000d",    # thumb
)])
assert PART_COLOURS.shape == (NUM_PARTS, 3) and len(PART_NAMES) == NUM_PARTS


def contact_colours(contact: np.ndarray) -> np.ndarray:
    """(N,) contact in [0, 1] → (N, 3) RGB of :data:`CONTACT_CMAP`."""
    import matplotlib

    c = np.clip(np.asarray(contact, dtype=np.float64), 0.0, 1.0)
    return matplotlib.colormaps[CONTACT_CMAP](c)[:, :3]


def part_colours(part: np.ndarray) -> np.ndarray:
    """(N,) int part ids in [0, 16) → (N, 3) RGB of :data:`PART_COLOURS`."""
    p = np.asarray(part).astype(np.int64)
    if p.size and (p.min() < 0 or p.max() >= NUM_PARTS):
        raise ValueError(f"part ids must lie in [0, {NUM_PARTS}), got [{p.min()}, {p.max()}]")
    return PART_COLOURS[p]


def direction_colours(direction: np.ndarray) -> np.ndarray:
    """(N, 3) unit directions → (N, 3) RGB = (d + 1) / 2 (x red, y green, z blue)."""
    d = np.asarray(direction, dtype=np.float64)
    norm = np.linalg.norm(d, axis=-1, keepdims=True)
    d = d / np.maximum(norm, 1e-9)
    return np.clip((d + 1.0) / 2.0, 0.0, 1.0)


def fade(colours: np.ndarray, contact: np.ndarray | None) -> np.ndarray:
    """Blend (N, 3) colours towards :data:`BACKGROUND` where contact < :data:`CONTACT_SHOWN`.

    Weight w = clip(c / CONTACT_SHOWN, 0, 1): full colour at touched points, background at
    c = 0. ``contact=None`` returns the colours unchanged.
    """
    if contact is None:
        return colours
    w = np.clip(np.asarray(contact, dtype=np.float64) / CONTACT_SHOWN, 0.0, 1.0)[:, None]
    return BACKGROUND * (1.0 - w) + colours * w
