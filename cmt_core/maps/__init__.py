"""Object-centric maps of a grasp (docs/maps_file.md): contact, part and direction per object point.

The same code serves every hand: it sees only the hand's surface points, their canonical
part labels and the part centres.

>>> maps = compute_maps(obj_points, obj_normals, hand_points, hand_parts, part_centres)
>>> maps.contact.shape, maps.part.shape, maps.direction.shape   # (B, N), (B, N), (B, N, 3)

or, from a hand model and its state, ``maps_from_hand(hand, state, obj_points, obj_normals)``.
Maps files: ``load_maps(path)`` gives an :class:`ObjectMaps`, ``maps.save(path)`` writes one.
The kinds of map are the table of :mod:`cmt_core.maps.kinds`.
"""

from __future__ import annotations

from .compute import compute_grasp_file_maps, compute_maps, maps_from_hand
from .contact import (
    CONTACT_GAMMA,
    CONTACT_SIGMA,
    ContactConfig,
    aligned_distance,
    contact_from_distance,
    contact_map,
    nearest_hand_point,
)
from .direction import direction_map
from .io import MapsFileError
from .kinds import MAP_KINDS, MAP_NAMES, MapKind, map_kind, map_names, register_map_kind
from .object_maps import ObjectMaps, load_maps
from .part import part_centroids, part_map, part_one_hot

__all__ = [
    "CONTACT_GAMMA",
    "CONTACT_SIGMA",
    "MAP_KINDS",
    "MAP_NAMES",
    "ContactConfig",
    "MapKind",
    "MapsFileError",
    "ObjectMaps",
    "aligned_distance",
    "compute_grasp_file_maps",
    "compute_maps",
    "contact_from_distance",
    "contact_map",
    "direction_map",
    "load_maps",
    "map_kind",
    "map_names",
    "maps_from_hand",
    "nearest_hand_point",
    "part_centroids",
    "part_map",
    "part_one_hot",
    "register_map_kind",
]
