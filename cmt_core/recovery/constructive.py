"""A simple constructive grasp, for tests and as a starting point, for any hand.

Place the open palm facing the object along an approach direction, slide it in until the
hand is about to touch, then close the joints until the fingertips touch the surface
without sinking into it. Only :class:`HandModel` is used, so it works for every hand.
"""

from __future__ import annotations

import weakref

import torch
from torch import Tensor

from ..hands.model import HandModel
from ..rotations import frame_from_axes


_FLAT_JOINTS: "weakref.WeakKeyDictionary[HandModel, Tensor]" = weakref.WeakKeyDictionary()


def flat_joints(hand: HandModel, steps: int = 60, lr: float = 0.05) -> Tensor:
    """(D,) joints that put every fingertip in the palm plane: a flat hand for sliding in.

    Found once per hand object by a few gradient steps from the open pose, and kept while
    the hand lives (moved along when the hand moves to another device).
    """
    cached = _FLAT_JOINTS.get(hand)
    if cached is not None:
        if cached.device != hand.device or cached.dtype != hand.dtype:
            cached = _FLAT_JOINTS[hand] = cached.to(hand.device, hand.dtype)
        return cached
    c, n, _ = hand.palm_vectors()
    joints = hand.open_joints[None].clone().requires_grad_(True)
    root = hand.make_pose(batch_size=1)[:, :9]
    opt = torch.optim.Adam([joints], lr=lr)
    for _ in range(steps):
        opt.zero_grad(set_to_none=True)
        tips = hand.forward(torch.cat([root, joints], dim=-1)).fingertips[0]
        height = (tips - c) @ n  # how far each tip stands out in front of the palm
        height.pow(2).sum().backward()
        opt.step()
        with torch.no_grad():
            joints.copy_(hand.clamp_joints(joints))
    flat = joints.detach()[0]
    _FLAT_JOINTS[hand] = flat
    return flat


def place_palm(
    hand: HandModel,
    object_sdf,
    centre: Tensor,
    approach: Tensor,
    roll_axis: Tensor,
    clearance: float = 0.01,
    max_distance: float = 0.4,
    step: float = 0.002,
) -> Tensor:
    """Flat-hand poses (B, 9 + D), palm normal = −approach, slid in along ``approach``.

    centre: (B, 3) object point the palm aims at; approach: (B, 3) unit vectors from the
    object towards the hand; roll_axis: (B, 3) where the fingers should point (made
    orthogonal to the approach). The hand stops when its palm comes within ``clearance``
    of the object, or just before any other point of it would sink into the object.
    """
    c, n, f = hand.palm_vectors()
    world = frame_from_axes(-approach, roll_axis)
    local = frame_from_axes(n[None], f[None])[0]
    rot = world @ local.T
    b = centre.shape[0]
    palm_points = hand.surface_parts == 0
    flat = flat_joints(hand)[None].expand(b, -1)
    distances = torch.arange(max_distance, 0.0, -step, dtype=hand.dtype, device=hand.device)
    chosen = torch.full((b,), float(distances[-1]), dtype=hand.dtype, device=hand.device)
    found = torch.zeros(b, dtype=torch.bool, device=hand.device)
    with torch.no_grad():
        for d in distances:
            palm_pos = centre + approach * d
            pose = hand.make_pose(palm_pos - rot @ c, rot, flat)
            state = hand.forward(pose)
            sd = object_sdf(state.surface_points)
            stop = (sd[:, palm_points].min(-1).values < clearance) | (sd.min(-1).values < 0)
            newly = stop & ~found
            chosen = torch.where(newly, d + step, chosen)
            found = found | stop
            if bool(found.all()):
                break
    palm_pos = centre + approach * chosen[:, None]
    return hand.make_pose(palm_pos - rot @ c, rot, flat)


def distal_gaps(hand: HandModel, state, object_sdf) -> Tensor:
    """(B, F) distance from each fingertip's distal part (its nearest surface point) to the object."""
    sd = object_sdf(state.surface_points)  # (B, P)
    masks = hand.surface_parts[None, :] == hand.fingertip_parts[:, None]  # (F, P)
    big = torch.full_like(sd, 1.0)
    return torch.stack([torch.where(m[None], sd, big).min(-1).values for m in masks], dim=-1)


def close_fingers(
    hand: HandModel,
    pose: Tensor,
    object_sdf,
    steps: int = 80,
    lr: float = 0.05,
    penetration_weight: float = 20.0,
    target_gap: float = 0.001,
) -> Tensor:
    """Move the joints (root fixed) until the distal parts touch the surface, without penetration.

    Minimises Σ_fingers |gap_f − target_gap| + w·Σ_points ReLU(−sdf(point)) over the joints,
    gap_f the distance of finger f's distal part to the object (:func:`distal_gaps`).
    """
    t, r6, q = hand.split_pose(pose, "6d")
    root = torch.cat([t, r6], dim=-1).detach()
    joints = q.detach().clone().requires_grad_(True)
    opt = torch.optim.Adam([joints], lr=lr)
    for _ in range(steps):
        opt.zero_grad(set_to_none=True)
        state = hand.forward(torch.cat([root, joints], dim=-1))
        gaps = distal_gaps(hand, state, object_sdf)
        pen = torch.relu(-object_sdf(state.surface_points))
        loss = (gaps - target_gap).abs().sum() + penetration_weight * pen.sum()
        loss.backward()
        opt.step()
        with torch.no_grad():
            joints.copy_(hand.clamp_joints(joints))
    return torch.cat([root, joints.detach()], dim=-1)


def constructive_grasp(
    hand: HandModel,
    object_sdf,
    object_points: Tensor,
    approach: Tensor,
    finger_axis: Tensor | None = None,
    steps: int = 80,
    shifts: tuple[float, ...] = (-0.04, -0.02, 0.0, 0.02, 0.04),
) -> Tensor:
    """Grasps (B, 9 + D) of the object from each approach direction (B, 3).

    object_points: (N, 3) object surface samples (their centroid is aimed at).
    finger_axis: (B, 3) desired finger direction; default: across the object's longest
    principal axis, orthogonal to the approach (the fingers wrap around the long axis).
    shifts: palm offsets along the finger axis tried per approach (m); the one whose
    fingertips end closest to the surface without penetration is kept.
    """
    approach = torch.nn.functional.normalize(approach.to(hand.device, hand.dtype), dim=-1)
    b = approach.shape[0]
    pts = object_points.to(hand.device, hand.dtype)
    centre = pts.mean(0, keepdim=True).expand(b, 3)
    if finger_axis is None:
        rel = pts - pts.mean(0)
        _, vecs = torch.linalg.eigh(rel.T @ rel)
        long_axis = vecs[:, -1][None].expand(b, 3)
        # fingers wrap around the long axis: point them across it
        finger_axis = torch.cross(approach, long_axis, dim=-1)
        degenerate = finger_axis.norm(dim=-1, keepdim=True) < 1e-3
        fallback = torch.cross(approach, vecs[:, 0][None].expand(b, 3), dim=-1)
        finger_axis = torch.where(degenerate, fallback, finger_axis)
    finger_axis = torch.nn.functional.normalize(finger_axis.to(hand.device, hand.dtype), dim=-1)
    # where along the fingers the object should sit depends on the hand's proportions and
    # the object's size: try a few palm offsets along the finger axis, keep the best
    shifts = torch.tensor(shifts, dtype=hand.dtype, device=hand.device)
    s = shifts.numel()
    aim = (centre[:, None] + shifts[None, :, None] * finger_axis[:, None]).reshape(b * s, 3)
    rep = lambda x: x.repeat_interleave(s, dim=0)
    pose = place_palm(hand, object_sdf, aim, rep(approach), rep(finger_axis))
    pose = close_fingers(hand, pose, object_sdf, steps=steps)
    with torch.no_grad():
        state = hand.forward(pose)
        score = distal_gaps(hand, state, object_sdf).abs().sum(-1) + 20 * torch.relu(-object_sdf(state.surface_points)).sum(-1)
    best = score.reshape(b, s).argmin(-1)
    return pose.reshape(b, s, -1)[torch.arange(b, device=pose.device), best]
