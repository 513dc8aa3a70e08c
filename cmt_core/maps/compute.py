"""The maps of grasps: computed from a hand's surface points, or from a grasp file.

The same code serves every hand: it sees only the hand's surface points, their canonical
part labels and the part centres.
"""

from __future__ import annotations

from pathlib import Path

import torch
from torch import Tensor

from ..parts import NUM_PARTS
from .contact import ContactConfig, aligned_distance, contact_from_distance
from .direction import direction_map
from .object_maps import ObjectMaps
from .part import part_centroids, part_map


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
    return ObjectMaps(contact, parts, direction, extras={"distance": distance, "nearest": nearest})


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


def compute_grasp_file_maps(grasp_path: str | Path, *, n_points: int = 2048, seed: int = 0,
                            device: str = "cpu") -> ObjectMaps:
    """Maps of every grasp in a grasp file on its object (needs the file's hand installed),
    with the object's points and normals and the hand and object names."""
    from ..grasp_file import load_grasp_file
    from ..objects.cloud import ObjectCloud
    from ..plugins import build_registry

    gs = load_grasp_file(grasp_path)
    mesh_path = gs.require_object_path()
    hand = build_registry().load_hand(gs.hand, device=device)
    cloud = ObjectCloud.from_file(mesh_path, n_points, scale=gs.object_scale, seed=seed)
    poses = gs.poses(hand)
    with torch.no_grad():
        state = hand.forward(poses)
        m = maps_from_hand(hand, state, cloud.points, cloud.normals)
    return ObjectMaps(m.contact, m.part, m.direction, points=cloud.points, normals=cloud.normals,
                      info={"hand": gs.hand, "object": str(mesh_path)})
