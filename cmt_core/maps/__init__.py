"""Object-centric maps of a grasp (docs/maps_file.md): contact, part and direction per object point.

The same code serves every hand: it sees only the hand's surface points, their canonical
part labels and the part centres.

>>> maps = compute_maps(obj_points, obj_normals, hand_points, hand_parts, part_centres)
>>> maps.contact.shape, maps.part.shape, maps.direction.shape   # (B, N), (B, N), (B, N, 3)

or, from a hand model and its state, ``maps_from_hand(hand, state, obj_points, obj_normals)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from ..parts import NUM_PARTS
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
from .part import part_centroids, part_map, part_one_hot

__all__ = [
    "CONTACT_GAMMA",
    "CONTACT_SIGMA",
    "MAP_NAMES",
    "ContactConfig",
    "ObjectMaps",
    "aligned_distance",
    "compute_maps",
    "contact_from_distance",
    "contact_map",
    "direction_map",
    "maps_from_hand",
    "nearest_hand_point",
    "part_centroids",
    "part_map",
    "part_one_hot",
]


#: the three maps, in cascade order
MAP_NAMES = ("contact", "part", "direction")


@dataclass
class ObjectMaps:
    """The maps of B grasps on one object of N points, object frame.

    One type from end to end: maps computed from a hand (:func:`compute_maps`, with
    ``distance`` and ``nearest``), maps sampled by the transfer model
    (:meth:`from_sampled`: no ``distance``/``nearest``), then the robust filter, recovery and
    the maps files. ``part`` and ``direction`` are None for contact-only maps.

    ``maps[i]`` / ``maps[a:b]`` / ``maps[index_tensor]`` select grasps; ``maps["contact"]``
    reads one map by name.
    """

    contact: Tensor  #: (B, N) in [0, 1]
    part: Tensor | None = None  #: (B, N) int64 canonical part ids
    direction: Tensor | None = None  #: (B, N, 3) unit, object frame, towards the part centre
    distance: Tensor | None = None  #: (B, N) aligned distance D, metres (maps from a hand)
    nearest: Tensor | None = None  #: (B, N) int64 index of the hand point attaining D (maps from a hand)

    def __post_init__(self):
        shape = tuple(self.contact.shape)
        for name in ("part", "distance", "nearest"):
            x = getattr(self, name)
            if x is not None and tuple(x.shape) != shape:
                raise ValueError(f"{name} map has shape {tuple(x.shape)}, the contact map {shape}")
        if self.direction is not None and tuple(self.direction.shape) != (*shape, 3):
            raise ValueError(f"direction map has shape {tuple(self.direction.shape)}, expected {(*shape, 3)}")

    @property
    def batch_size(self) -> int:
        return int(self.contact.shape[0])

    @property
    def num_points(self) -> int:
        return int(self.contact.shape[-1])

    @property
    def has_parts(self) -> bool:
        """Both the part and the direction map are present (else: contact-only)."""
        return self.part is not None and self.direction is not None

    def _map(self, fn) -> "ObjectMaps":
        return ObjectMaps(*(None if x is None else fn(x) for x in (self.contact, self.part, self.direction,
                                                                    self.distance, self.nearest)))

    def detach(self) -> "ObjectMaps":
        return self._map(lambda x: x.detach())

    def to(self, device) -> "ObjectMaps":
        return self._map(lambda x: x.to(device))

    def cpu(self) -> "ObjectMaps":
        return self._map(lambda x: x.cpu())

    def __getitem__(self, index):
        """Select grasps, e.g. ``maps[0:1]`` (keeps the batch dimension for slices), or read
        a map by name (``maps["contact"]``)."""
        if isinstance(index, str):
            if index not in MAP_NAMES + ("distance", "nearest"):
                raise KeyError(index)
            return getattr(self, index)
        return self._map(lambda x: x[index])

    @classmethod
    def from_sampled(cls, maps) -> "ObjectMaps":
        """From a mapping with ``contact`` and optionally ``part`` and ``direction`` (what
        :meth:`~cmt_core.diffusion.CascadedTransferModel.sample` returns; other keys, such
        as ``part_probs``, are ignored)."""
        return cls(maps["contact"], maps.get("part"), maps.get("direction"))

    @classmethod
    def cat(cls, parts) -> "ObjectMaps":
        """Concatenate along the batch; the maps present in the first are kept."""
        parts = list(parts)
        if not parts:
            raise ValueError("no maps to concatenate")
        fields = ("contact", "part", "direction", "distance", "nearest")
        return cls(*(None if getattr(parts[0], f) is None else torch.cat([getattr(p, f) for p in parts])
                     for f in fields))

    def arrays(self) -> dict:
        """NumPy arrays of the present maps among contact, part and direction (for files and plots)."""
        return {m: getattr(self, m).detach().cpu().numpy() for m in MAP_NAMES if getattr(self, m) is not None}


def compute_maps(
    object_points: Tensor,
    object_normals: Tensor,
    hand_points: Tensor,
    hand_parts: Tensor,
    part_centres: Tensor | None = None,
    part_mask: Tensor | None = None,
    *,
    config: ContactConfig = ContactConfig(),
) -> ObjectMaps:
    """All three maps, batched over poses. Every input is in the object frame.

    object_points, object_normals: (N, 3) or (B, N, 3), metres / unit outward.
    hand_points: (B, P, 3) or (P, 3) surface samples; hand_parts: (P,) canonical part ids.
    part_centres: (B, J, 3); ``None`` uses the centroid of each part's points.
    part_mask: (J,) bool, parts the hand has; a label outside it raises ``ValueError``.
    Contact and direction are differentiable w.r.t. the hand points and part centres.
    """
    hand_parts = hand_parts.to(hand_points.device).long()
    if hand_points.shape[-2] != hand_parts.shape[0]:
        raise ValueError(f"{hand_points.shape[-2]} hand points but {hand_parts.shape[0]} part labels")
    if part_mask is not None:
        mask = part_mask.to(hand_parts.device).bool()
        if mask.shape != (NUM_PARTS,):
            raise ValueError(f"part_mask must have shape ({NUM_PARTS},), got {tuple(mask.shape)}")
        if hand_parts.numel() and not mask[hand_parts].all():
            missing = sorted(set(hand_parts[~mask[hand_parts]].tolist()))
            raise ValueError(f"hand points are labelled with parts {missing} that part_mask marks as absent")
    if part_centres is None:
        part_centres, _ = part_centroids(hand_points, hand_parts)
    distance, nearest = aligned_distance(object_points, object_normals, hand_points, gamma=config.gamma)
    contact = contact_from_distance(distance, sigma=config.sigma)
    parts = part_map(nearest, hand_parts)
    direction = direction_map(object_points, parts, part_centres, object_normals)
    return ObjectMaps(contact=contact, part=parts, direction=direction, distance=distance, nearest=nearest)


def maps_from_hand(hand, state, object_points: Tensor, object_normals: Tensor, *,
                   config: ContactConfig = ContactConfig()) -> ObjectMaps:
    """:func:`compute_maps` for a :class:`~cmt_core.hands.model.HandModel` and its state."""
    return compute_maps(
        object_points.to(state.surface_points.device, state.surface_points.dtype),
        object_normals.to(state.surface_points.device, state.surface_points.dtype),
        state.surface_points,
        hand.surface_parts,
        state.part_centres,
        hand.part_mask,
        config=config,
    )
