"""From maps to grasps: robust filter, then recovery — whoever made the maps.

The maps (an :class:`~cmt_core.maps.ObjectMaps`) may come from a grasp of another hand, from
the diffusion model, or from a user's own predictor. A missing part or direction map falls
back to contact-only recovery.
"""

from __future__ import annotations

import warnings

import torch
from torch import Tensor

from ..hands.model import HandModel
from ..maps import ObjectMaps
from ..robust_filter import FilterConfig, FilterResult, filter_maps
from .config import RecoveryConfig
from .recover import GraspRecovery, RecoveryResult
from .targets import RecoveryTargets, remap_parts


def build_targets(
    hand: HandModel,
    points: Tensor,
    normals: Tensor,
    maps: ObjectMaps | Tensor,
    part: Tensor | None = None,
    direction: Tensor | None = None,
    *,
    use_filter: bool = True,
    filter_config: FilterConfig = FilterConfig(),
) -> tuple[RecoveryTargets, FilterResult | None]:
    """Targets for ``hand`` from maps of B grasps on one object.

    points, normals: (N, 3) or (B, N, 3); maps: :class:`ObjectMaps` with contact (B, N) and
    optionally part (B, N) int64, direction (B, N, 3) and any other registered kind (the
    older form, the contact map (B, N) with ``part`` and ``direction`` beside it, is still
    read). Every map is checked, put on the hand's device (floating maps in its dtype) and
    tidied as its kind says. With both part and direction the robust filter marks the
    reliable points and estimates part centres (on the hand's own parts: the labels are
    first re-expressed for this hand, see :func:`remap_parts`).
    """
    maps = _as_maps(maps, part, direction)
    b = maps.batch_size
    kw = dict(dtype=hand.dtype, device=hand.device)
    points = points.to(**kw)
    normals = normals.to(**kw)
    if points.ndim == 2:
        points = points[None].expand(b, -1, -1)
        normals = normals[None].expand(b, -1, -1)
    if tuple(points.shape[:2]) != (b, maps.num_points):
        raise ValueError(f"contact map {(b, maps.num_points)} does not match {points.shape[1]} object points")
    maps = maps.to(hand.device, hand.dtype).tidied()
    if (maps.part is None) != (maps.direction is None):
        which = "part" if maps.part is None else "direction"
        warnings.warn(f"no {which} map: recovering from the contact map only", stacklevel=2)
        maps = maps.with_maps(part=None, direction=None)
    if maps.part is None:
        return RecoveryTargets(points, normals, maps), None
    own = remap_parts(maps.part, hand.part_mask)
    maps = maps.with_maps(part=own)
    result = None
    if use_filter:
        result = filter_maps(points, maps, part_mask=hand.part_mask, config=filter_config)
        reliable = result.reliable & (own >= 0)
        centres, valid = result.part_centres.to(**kw), result.part_valid
    else:
        reliable = own >= 0
        centres = valid = None
    return RecoveryTargets(points, normals, maps, reliable=reliable, part_centres=centres, part_valid=valid), result


def _as_maps(maps, part, direction) -> ObjectMaps:
    """``maps`` as a checked :class:`ObjectMaps` (from the older loose tensors where given so)."""
    if isinstance(maps, ObjectMaps):
        if part is not None or direction is not None:
            raise TypeError("pass the part and direction maps inside the ObjectMaps, not beside it")
    else:
        loose = {"contact": (maps, 2), "part": (part, 2), "direction": (direction, 3)}
        given = {}
        for name, (x, ndim) in loose.items():
            if x is None:
                continue
            x = torch.as_tensor(x)
            if x.ndim == ndim - 1:
                x = x[None]
            if x.ndim != ndim:
                raise ValueError(f"{name} map must have {ndim} dimensions (batch first), got shape {tuple(x.shape)}")
            given[name] = x
        maps = ObjectMaps(**given)
    for name, x in maps.items():
        if x.is_floating_point() and not torch.isfinite(x).all():
            raise ValueError(f"{name} map contains NaN or infinity")
    return maps


def recover_from_maps(
    hand: HandModel,
    object_sdf,
    points: Tensor,
    normals: Tensor,
    maps: ObjectMaps | Tensor,
    part: Tensor | None = None,
    direction: Tensor | None = None,
    *,
    config: RecoveryConfig = RecoveryConfig(),
    filter_config: FilterConfig = FilterConfig(),
    use_filter: bool = True,
    init_poses: Tensor | None = None,
) -> RecoveryResult:
    """Grasps (one per map row) of ``hand`` from maps on an object; see :func:`build_targets`."""
    targets, _ = build_targets(
        hand, points, normals, maps, part, direction, use_filter=use_filter, filter_config=filter_config
    )
    return GraspRecovery(hand, config).recover(targets, object_sdf, init_poses=init_poses)
