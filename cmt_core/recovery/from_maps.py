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
from ..robust_filter import FilterConfig, FilterResult, robust_filter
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
    optionally part (B, N) int64 and direction (B, N, 3) — or the contact map (B, N) alone,
    with ``part`` and ``direction`` given separately. With both part and direction the robust
    filter marks the reliable points and estimates part centres (on the hand's own parts: the
    labels are first re-expressed for this hand, see :func:`remap_parts`).
    """
    contact, part, direction = _unpack(maps, part, direction)
    contact = _check_map("contact", contact, 2)
    b = contact.shape[0]
    kw = dict(dtype=hand.dtype, device=hand.device)
    points = points.to(**kw)
    normals = normals.to(**kw)
    if points.ndim == 2:
        points = points[None].expand(b, -1, -1)
        normals = normals[None].expand(b, -1, -1)
    contact = contact.to(**kw).clamp(0, 1)
    if points.shape[:2] != contact.shape:
        raise ValueError(f"contact map {tuple(contact.shape)} does not match {points.shape[1]} object points")
    if (part is None) != (direction is None):
        which = "part" if part is None else "direction"
        warnings.warn(f"no {which} map: recovering from the contact map only", stacklevel=2)
        part = direction = None
    if part is None:
        return RecoveryTargets(points, normals, contact), None
    part = _check_map("part", part, 2).to(hand.device).long()
    direction = torch.nn.functional.normalize(_check_map("direction", direction, 3).to(**kw), dim=-1)
    own = remap_parts(part, hand.part_mask)
    result = None
    if use_filter:
        usable = contact * (own >= 0).to(contact.dtype)
        result = robust_filter(points, own.clamp_min(0), direction, usable, part_mask=hand.part_mask, config=filter_config)
        reliable = result.reliable & (own >= 0)
        centres, valid = result.part_centres.to(**kw), result.part_valid
    else:
        reliable = own >= 0
        centres = valid = None
    return RecoveryTargets(points, normals, contact, own, direction, reliable, centres, valid), result


def _unpack(maps, part, direction):
    """(contact, part, direction) of an :class:`ObjectMaps`, or of the loose tensors."""
    if isinstance(maps, ObjectMaps):
        if part is not None or direction is not None:
            raise TypeError("pass the part and direction maps inside the ObjectMaps, not beside it")
        return maps.contact, maps.part, maps.direction
    return maps, part, direction


def _check_map(name: str, x: Tensor, ndim: int) -> Tensor:
    x = torch.as_tensor(x)
    if x.ndim == ndim - 1:
        x = x[None]
    if x.ndim != ndim:
        raise ValueError(f"{name} map must have {ndim} dimensions (batch first), got shape {tuple(x.shape)}")
    if x.is_floating_point() and not torch.isfinite(x).all():
        raise ValueError(f"{name} map contains NaN or infinity")
    return x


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
