"""Initial poses of synthesis restarts: the open palm facing the task's allowed region.

For each restart b:

1. a target point t_b is drawn among the allowed-part samples (those facing the task's
   approach side when it has one, cos > 0.3);
2. the approach direction a_b (object → hand) is the task's approach, else the outward
   normal at t_b, perturbed by ``init_approach_noise``;
3. the palm aims at the centroid of the allowed samples within 3 cm of t_b (inside a thin
   part, so a claw-like hand straddles it); the fingers point across the allowed region's local long axis (principal axis of the
   allowed samples within 3 cm of t_b), so they wrap around a handle rather than along it,
   with a random sign and a random roll (std 0.3 rad);
4. joints start at the open pose, closed by U(0, ``init_joint_close``) of their range;
5. the hand slides in along −a_b from beyond its own reach until its first sampled point
   comes within ``init_clearance`` of the object (:func:`slide_in`).

All poses (B, 9 + D) are in the object frame.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

from ..hands.model import HandModel
from ..rotations import frame_from_axes
from .region import TaskRegion

LOCAL_RADIUS = 0.03  #: m, neighbourhood of the target point: local long axis and aim point
ROLL_NOISE = 0.3  #: rad
SLIDE_STEPS = 24  #: distances tried by :func:`slide_in`


def _perturb(v: Tensor, std: float, g: torch.Generator) -> Tensor:
    """Unit vectors (B, 3) turned by a random angle ~ |N(0, std)| about a random axis."""
    noise = torch.randn(v.shape, generator=g, dtype=v.dtype).to(v.device)
    noise = noise - (noise * v).sum(-1, keepdim=True) * v
    noise = torch.nn.functional.normalize(noise, dim=-1)
    angle = (torch.randn(v.shape[0], 1, generator=g, dtype=v.dtype).abs() * std).to(v.device)
    return torch.nn.functional.normalize(v * torch.cos(angle) + noise * torch.sin(angle), dim=-1)


def approach_frames(region: TaskRegion, batch: int, noise: float, g: torch.Generator) -> tuple[Tensor, Tensor, Tensor]:
    """Aim points (B, 3), approach directions (B, 3) and finger directions (B, 3)."""
    pts, nrm = region.allowed_points, region.allowed_normals
    pool = torch.arange(len(pts), device=pts.device)
    if region.approach is not None:
        facing = (nrm @ region.approach) > 0.3
        if bool(facing.any()):
            pool = pool[facing]
    pick = pool[torch.randint(len(pool), (batch,), generator=g).to(pts.device)]
    target = pts[pick]
    base = region.approach[None].expand(batch, 3) if region.approach is not None else nrm[pick]
    approach = _perturb(torch.nn.functional.normalize(base, dim=-1), noise, g)
    # local long axis of the allowed region around each target
    near = (torch.cdist(target, pts) < LOCAL_RADIUS).to(pts.dtype)  # (B, S)
    w = near / near.sum(-1, keepdim=True).clamp_min(1)
    mean = w @ pts
    rel = pts[None] - mean[:, None]
    cov = torch.einsum("bs,bsi,bsj->bij", w, rel, rel) + 1e-9 * torch.eye(3, dtype=pts.dtype, device=pts.device)
    _, vecs = torch.linalg.eigh(cov)
    long_axis = vecs[..., -1]
    # aim at the local patch's centroid: inside a thin part (a handle's axis), on a flat one
    # just below its surface, so a claw closes around the part rather than beside it
    aim = mean
    finger = torch.cross(approach, long_axis, dim=-1)
    weak = finger.norm(dim=-1, keepdim=True) < 0.2
    fallback = torch.cross(approach, _perturb(approach, math.pi / 2, g), dim=-1)
    finger = torch.nn.functional.normalize(torch.where(weak, fallback, finger), dim=-1)
    sign = torch.where(torch.rand(batch, 1, generator=g) < 0.5, -1.0, 1.0).to(finger)
    finger = finger * sign
    roll = (torch.randn(batch, 1, generator=g, dtype=pts.dtype) * ROLL_NOISE).to(pts.device)
    side = torch.cross(approach, finger, dim=-1)
    finger = finger * torch.cos(roll) + side * torch.sin(roll)
    return aim, approach, finger


def slide_in(hand: HandModel, poses: Tensor, approach: Tensor, sdf, points: Tensor, clearance: float) -> Tensor:
    """Move each pose along −approach to just before first touch.

    poses: (B, 9 + D) with the palm at the target point; approach (B, 3); ``points`` (Q,)
    surface indices tested. Tries ``SLIDE_STEPS`` distances from the hand's reach + 5 cm down
    to 0 and keeps, per pose, the smallest distance from which every farther one was clear.
    """
    b = poses.shape[0]
    with torch.no_grad():
        open_state = hand.forward(hand.make_pose(batch_size=1))
        c, _, _ = hand.palm_vectors()
        reach = float((open_state.surface_points[0] - c).norm(dim=-1).max())
        dists = torch.linspace(reach + 0.05, 0.0, SLIDE_STEPS, dtype=hand.dtype, device=hand.device)
        k = len(dists)
        shifted = poses[None].repeat(k, 1, 1)
        shifted[..., 0:3] = shifted[..., 0:3] + dists[:, None, None] * approach[None]
        state = hand.forward(shifted.reshape(k * b, -1))
        sd = sdf(state.surface_points[:, points]).min(-1).values.reshape(k, b)
        clear = sd >= clearance
        still = torch.cumprod(clear.to(torch.int64), dim=0).bool()  # clear at this and every farther distance
        last = still.sum(0).clamp_min(1) - 1  # index of the nearest such distance
        chosen = dists[last]
    out = poses.clone()
    out[:, 0:3] = out[:, 0:3] + chosen[:, None] * approach
    return out


def initial_poses(
    hand: HandModel,
    region: TaskRegion,
    sdf,
    batch: int,
    *,
    approach_noise: float,
    joint_close: float,
    clearance: float,
    test_points: Tensor,
    generator: torch.Generator,
) -> Tensor:
    """(B, 9 + D) restarts facing the allowed region (see the module docstring)."""
    region = region.to(hand.device, hand.dtype)
    target, approach, finger = approach_frames(region, batch, approach_noise, generator)
    c, n, f = hand.palm_vectors()
    world = frame_from_axes(-approach, finger)
    local = frame_from_axes(n[None], f[None])[0]
    rot = world @ local.T
    lo, hi = hand.joint_limits
    open_j = hand.open_joints
    u = torch.rand(batch, hand.num_joints, generator=generator, dtype=hand.dtype).to(hand.device)
    joints = hand.clamp_joints(open_j + u * joint_close * (hi - open_j))
    trans = target - (rot @ c[:, None])[..., 0]
    poses = hand.make_pose(trans, rot, joints)
    return slide_in(hand, poses, approach, sdf, test_points, clearance)
