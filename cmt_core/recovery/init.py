"""Initial poses for recovery: fits of the hand's own part centres, and palm approaches.

All functions return (B, 9 + D) poses in the object frame.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

from ..hands.model import HandModel
from ..rotations import axis_angle_to_matrix, frame_from_axes, kabsch


def _open_part_centres(hand: HandModel) -> Tensor:
    """(J, 3) part centres of the open hand in its root frame."""
    with torch.no_grad():
        return hand.forward(hand.make_pose(batch_size=1)).part_centres[0]


def kabsch_init(hand: HandModel, centres: Tensor, valid: Tensor, standoff: float = 0.02) -> tuple[Tensor, Tensor]:
    """Fit the open hand's part centres to estimated centres Ĵ.

    centres: (B, J, 3); valid: (B, J) bool. Returns poses (B, 9 + D) and ok (B,) — False
    where fewer than 3 parts are valid (the pose is then meaningless). The fitted hand is
    moved back by ``standoff`` along its palm normal: the open fingers reach farther than
    the closed ones the maps describe.
    """
    own = _open_part_centres(hand)[None].expand(centres.shape[0], -1, -1)
    present = hand.part_mask[None] & valid
    ok = present.sum(-1) >= 3
    w = present.to(hand.dtype) + 1e-6 * (~present).to(hand.dtype)
    rot, trans = kabsch(own, centres, w)
    _, normal, _ = hand.palm_vectors()
    trans = trans - standoff * (rot @ normal)
    return hand.make_pose(trans, rot), ok


def pose_adam(groups: list[dict]) -> torch.optim.Adam:
    """Adam over a pose's parameter groups, fused into one kernel where this torch build
    supports it for the parameters' device (CPU fusion came with torch 2.4), the plain
    implementation otherwise. Recovery updates three small tensors a step, so fusion
    removes most of the optimiser's per-step overhead."""
    try:
        return torch.optim.Adam(groups, fused=True)
    except (RuntimeError, TypeError, ValueError):
        return torch.optim.Adam(groups)


def fit_part_centres(
    hand: HandModel, poses: Tensor, centres: Tensor, valid: Tensor, steps: int = 30,
    lr: tuple[float, float, float] = (2e-3, 1e-2, 3e-2),
) -> Tensor:
    """Move poses (root and joints) so the hand's part centres reach estimated ones.

    poses: (B, 9 + D); centres: (B, J, 3) estimated centres Ĵ; valid: (B, J) bool. Minimises
    Σ_j valid_j ‖c_j(q) − Ĵ_j‖² (cm²) over the parts the hand has, with Adam at the step
    sizes ``lr`` (translation m, 6D rotation, joints rad) and joints kept within limits.
    Unlike :func:`kabsch_init` (a rigid fit of the open hand) this also bends the fingers
    towards the parts the maps place, so the energy's contact term, which reaches only a
    few centimetres, has something to work with. Returns the fitted (B, 9 + D) poses.
    """
    weight = (valid & hand.part_mask[None]).to(hand.dtype)
    if steps <= 0 or not bool(weight.any()):
        return poses
    centres = torch.where(weight[..., None] > 0, centres, 0.0)  # invalid entries may hold anything
    t, r, q = (x.detach().clone().requires_grad_(True) for x in hand.split_pose(poses, "6d"))
    opt = pose_adam([{"params": [t], "lr": lr[0]}, {"params": [r], "lr": lr[1]}, {"params": [q], "lr": lr[2]}])
    for _ in range(steps):
        opt.zero_grad(set_to_none=True)
        error = ((hand.part_centres(torch.cat([t, r, q], dim=-1)) - centres) ** 2).sum(-1) * 1e4  # cm²
        (error * weight).sum().backward()
        opt.step()
        with torch.no_grad():
            q.copy_(hand.clamp_joints(q))
    return torch.cat([t, r, q], dim=-1).detach()


def approach_init(
    hand: HandModel,
    points: Tensor,
    normals: Tensor,
    contact: Tensor,
    rolls: Tensor,
    standoff: float = 0.02,
    threshold: float = 0.5,
) -> Tensor:
    """Palm facing the contact region from outside, rolled about the approach axis.

    points, normals: (B, N, 3); contact: (B, N); rolls: (B,) radians. The palm centre is put
    at the contact centroid plus ``standoff`` + the distance the open fingers need, along
    the mean contact normal; the palm normal points back at the object.
    """
    w = contact * (contact > threshold * contact.amax(-1, keepdim=True)).to(contact.dtype)
    w = w / w.sum(-1, keepdim=True).clamp_min(1e-9)
    centroid = (w[..., None] * points).sum(1)
    mean_n = torch.nn.functional.normalize((w[..., None] * normals).sum(1), dim=-1)
    # principal in-surface axis of the contact region, for the finger direction
    rel = points - centroid[:, None]
    cov = (w[..., None, None] * rel[..., :, None] * rel[..., None, :]).sum(1)
    cov = cov - (cov @ mean_n[..., None]) @ mean_n[:, None, :]
    _, vecs = torch.linalg.eigh(cov)
    axis = vecs[..., -1]
    axis = torch.nn.functional.normalize(axis - (axis * mean_n).sum(-1, keepdim=True) * mean_n, dim=-1)
    # roll the finger axis about the approach axis
    finger = axis_angle_to_matrix(mean_n * rolls[:, None]) @ axis[..., None]
    world = frame_from_axes(-mean_n, finger[..., 0])  # columns: finger, palm normal, side
    c, n, f = hand.palm_vectors()
    local = frame_from_axes(n[None], f[None])[0]
    rot = world @ local.T
    reach = _finger_reach(hand)
    palm_pos = centroid + mean_n * (standoff + reach)
    trans = palm_pos - (rot @ c)
    return hand.make_pose(trans, rot)


def _finger_reach(hand: HandModel) -> float:
    """How far the open fingertips stand out in front of the palm (m, ≥ 0)."""
    with torch.no_grad():
        tips = hand.forward(hand.make_pose(batch_size=1)).fingertips[0]
    c, n, _ = hand.palm_vectors()
    return float(((tips - c) @ n).clamp_min(0).mean())


def perturb(pose: Tensor, hand: HandModel, rot_std: float, trans_std: float, generator: torch.Generator) -> Tensor:
    """Random rotation about the palm centre and translation noise, (B, 9 + D) → same."""
    b = pose.shape[0]
    t, r, q = hand.split_pose(pose)
    aa = torch.randn(b, 3, generator=generator, dtype=pose.dtype).to(pose.device) * rot_std
    dr = axis_angle_to_matrix(aa)
    c, _, _ = hand.palm_vectors()
    centre = (r @ c) + t
    r2 = dr @ r
    t2 = centre - (r2 @ c) + torch.randn(b, 3, generator=generator, dtype=pose.dtype).to(pose.device) * trans_std
    return hand.make_pose(t2, r2, q)


def roll_angles(restarts: int, dtype=torch.float32) -> Tensor:
    """Evenly spread roll angles for ``restarts`` approach starts."""
    return torch.arange(restarts, dtype=dtype) * (2 * math.pi / max(restarts, 1))


def palm_aligned_pose(source: HandModel, source_pose: Tensor, target: HandModel) -> Tensor:
    """Root poses of ``target`` whose palm frame matches ``source``'s (open joints).

    source_pose: (B, 9 + D_source). The palm centres coincide and the palm normals and
    finger directions agree, so a template grasp of one hand starts another hand's
    recovery in the same place.
    """
    _, rs, _ = source.split_pose(source_pose)
    ts = source_pose[:, :3]
    cs, ns, fs = (x.to(source_pose) for x in source.palm_vectors())
    ct, nt, ft = target.palm_vectors()
    world = frame_from_axes((rs @ ns), (rs @ fs))
    local = frame_from_axes(nt[None], ft[None])[0]
    rot = (world @ local.T).to(target.dtype)
    centre = (rs @ cs + ts).to(target.dtype)
    return target.make_pose(centre - rot @ ct, rot)
