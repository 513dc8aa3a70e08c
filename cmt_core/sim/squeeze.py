"""The pre-grasp squeeze of the lift protocol (paper appendix A.4, after GenDexGrasp).

A grasp found by optimisation touches the object but pushes on it with no force; a position
controller holding exactly that pose would let the object slip. So before simulating, the
joints' position targets are moved a little *into* the object:

1. select the hand surface points whose signed distance to the object is below
   ``SELECT_DISTANCE`` (5 mm; points slightly inside count too) and whose outward normal
   faces the object (``n_hand · u > FACING_COS`` with ``u`` the push direction below);
2. each selected point's target is the point moved ``PUSH_DISTANCE`` (2 mm) along ``u``:
   the unit vector to its nearest object point, or, when the point is inside or within
   0.1 mm of the surface (where that vector is undefined or points outwards), the inward
   normal of the nearest triangle;
3. one gradient step on the joints (root fixed) of E(q) = Σ_i w_i ‖p_i(q) − target_i‖²,
   q' = q − α ∇E / ‖∇E‖, with the step α chosen so the selected points move
   ``PUSH_DISTANCE`` on (weighted) average to first order (α = 2 mm / Σ w_i ‖J_i ĝ‖ / Σ w_i,
   the Jacobian-vector product taken by a forward finite difference); each joint moves by
   at most ``MAX_JOINT_STEP`` and the result is clamped to the joint limits.

   The weights ``w_i = 1 / (selected points on i's canonical part)`` give every touching part
   the same say. With plain sums a finger lying along the object outvotes a fingertip, and
   on hands with wrist joints the step then moves the whole hand towards that finger, which
   pulls the opposing fingertip *off* the object (measured on the ShadowHand pinch: the index
   went 2 mm in, the thumb 0.7 mm out). For the same reason the step leaves joints that move
   the palm (wrist joints) unchanged (:func:`finger_joint_mask`): like the root, they move
   the whole hand and so cannot squeeze.

The squeezed joints become the position targets of the drives; the simulation starts from
the unsqueezed pose, so the fingers press on the object with the drives' stiffness times
roughly 2 mm.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from ..hands.model import ROOT_DIMS
from ..parts import NUM_PARTS

SELECT_DISTANCE = 0.005  #: m, the paper's 5 mm
PUSH_DISTANCE = 0.002  #: m, the paper's 2 mm
FACING_COS = 0.0  #: a selected point's normal must lie in the hemisphere facing the object
MAX_JOINT_STEP = 0.3  #: rad (or m for prismatic joints): cap of one joint's change
_FD_STEP = 1e-3  #: finite-difference step along the unit gradient direction


@dataclass
class SqueezeResult:
    joints: Tensor  #: (B, D) squeezed joint values (the drive targets)
    selected: list[int]  #: (B,) number of selected hand points per grasp
    mean_motion: list[float]  #: (B,) first-order mean motion of the selected points, m


def finger_joint_mask(hand, poses: Tensor) -> Tensor:
    """(B, D) bool: joints that do not move the palm (canonical part 0) at ``poses``.

    Joints that move the palm (a ShadowHand's WRJ1/WRJ2) move the whole hand, like the root;
    the squeeze leaves them alone. Found by a finite difference of the palm's surface points
    per joint (one batched forward pass). A hand without palm points keeps every joint.
    """
    B, D = poses.shape[0], hand.num_joints
    palm = hand.surface_parts == 0
    if D == 0 or not bool(palm.any()):
        return torch.ones(B, D, dtype=torch.bool, device=poses.device)
    eye = torch.eye(D, dtype=poses.dtype, device=poses.device) * _FD_STEP
    probe = poses.repeat_interleave(D + 1, dim=0).clone()  # (B (D+1), 9 + D)
    probe[:, ROOT_DIMS:] += torch.cat([torch.zeros(1, D, dtype=poses.dtype, device=poses.device), eye]).repeat(B, 1)
    with torch.no_grad():
        pts = hand.forward(probe).surface_points[:, palm].reshape(B, D + 1, -1, 3)
    moved = (pts[:, 1:] - pts[:, :1]).norm(dim=-1).amax(dim=-1)  # (B, D)
    return moved < 1e-7


def _part_balanced_weights(mask: Tensor, parts: Tensor) -> Tensor:
    """(B, P) weights: 1 / (selected points of the same canonical part), 0 if unselected."""
    onehot = torch.nn.functional.one_hot(parts, NUM_PARTS).to(torch.float64)  # (P, J)
    counts = mask.to(torch.float64) @ onehot  # (B, J)
    per_point = counts[:, parts]  # (B, P)
    return torch.where(mask, 1.0 / per_point.clamp_min(1.0), torch.zeros_like(per_point))


def squeeze_joints(hand, poses: Tensor, geometry, select: float = SELECT_DISTANCE, push: float = PUSH_DISTANCE) -> SqueezeResult:
    """Squeezed joint targets for (B, 9 + D) object-frame ``poses``.

    ``geometry``: a :class:`~cmt_core.sim.object_geometry.ObjectGeometry`. ``select`` and
    ``push`` (m) replace ``SELECT_DISTANCE`` and ``PUSH_DISTANCE`` (a protocol's
    ``squeeze_select`` / ``squeeze_push``). Grasps with no selected point keep their joints.
    """
    poses = poses.detach()
    B = poses.shape[0]
    root, joints = poses[:, :ROOT_DIMS], poses[:, ROOT_DIMS:]
    with torch.no_grad():
        state = hand.forward(poses)
    pts = state.surface_points.double().cpu().numpy()  # (B, P, 3)
    nrm = state.surface_normals.double().cpu().numpy()
    targets = np.zeros_like(pts)
    mask = np.zeros(pts.shape[:2], dtype=bool)
    for b in range(B):
        q = geometry.query(pts[b], max_distance=select)
        near = np.isfinite(q.distance) & (q.distance < select)
        to_closest = q.closest - pts[b]
        dist = np.linalg.norm(to_closest, axis=1, keepdims=True)
        outside = (q.distance > 1e-4)[:, None]
        u = np.where(outside, to_closest / np.maximum(dist, 1e-12), -q.normal)
        u = np.nan_to_num(u)
        facing = np.einsum("ij,ij->i", nrm[b], u) > FACING_COS
        mask[b] = near & facing
        targets[b] = pts[b] + push * u

    selected = mask.sum(axis=1)
    if not selected.any():
        return SqueezeResult(joints.clone(), selected.tolist(), [0.0] * B)

    m = torch.as_tensor(mask, device=poses.device)
    w = _part_balanced_weights(m, hand.surface_parts.to(poses.device)).to(poses.dtype)  # (B, P)
    tgt = torch.as_tensor(targets, dtype=poses.dtype, device=poses.device)
    q = joints.clone().requires_grad_(True)
    with torch.enable_grad():
        st = hand.forward(torch.cat([root, q], dim=1))
        err = ((st.surface_points - tgt) ** 2).sum(-1)  # (B, P)
        energy = (err * w).sum()
        (grad,) = torch.autograd.grad(energy, q)
    grad = grad * finger_joint_mask(hand, poses).to(grad.dtype)  # wrist joints are held like the root
    gnorm = grad.norm(dim=1, keepdim=True)
    direction = -grad / gnorm.clamp_min(1e-12)
    with torch.no_grad():
        moved = hand.forward(torch.cat([root, joints + _FD_STEP * direction], dim=1)).surface_points
        rate = ((moved - state.surface_points).norm(dim=-1) * w).sum(1) / w.sum(1).clamp_min(1e-12) / _FD_STEP  # (B,)
        step = torch.where(rate > 1e-9, push / rate.clamp_min(1e-9), torch.zeros_like(rate))
        delta = (direction * step[:, None]).clamp(-MAX_JOINT_STEP, MAX_JOINT_STEP)
        ok = (m.sum(1) > 0) & (gnorm[:, 0] > 1e-12)
        delta = torch.where(ok[:, None], delta, torch.zeros_like(delta))
        out = hand.clamp_joints(joints + delta)
        motion = (rate * step).where(ok, torch.zeros_like(rate))
    return SqueezeResult(out, selected.tolist(), motion.tolist())


#: DexGraspNet's gain on the squeeze gradient (``validate_grasps.py``'s ``grad_move``)
DEXGRASPNET_GAIN = 500.0


def squeeze_joints_dexgraspnet(hand, poses: Tensor, geometry, select: float = 0.001, push: float = 0.001,
                               gain: float = DEXGRASPNET_GAIN) -> SqueezeResult:
    """Squeezed joint targets by DexGraspNet's own rule (its ``validate_grasps.py``).

    Per canonical hand part (DexGraspNet takes one point per link; a ShadowHand part is
    its knuckle and phalanx), the surface point deepest towards the object is selected
    when its signed distance is below ``select``; its target is ``push`` further along the
    inward direction (as in :func:`squeeze_joints`). Then one *unnormalised* gradient step
    of E(q) = Σ ‖p_i(q) − target_i‖² on the joints: q' = q − ``gain`` · ∇E, clamped to the
    joint limits; joints that move the palm (wrists, which DexGraspNet's hand model does
    not have) stay. Unlike :func:`squeeze_joints`, the step is not scaled to a chosen
    motion: the points' targets move by ``gain · 2 · J Jᵀ (push · u)``, which for the
    ShadowHand's long fingers is centimetres, clamped by the joint limits (the object
    stops the fingers; the drives then press on it).
    """
    poses = poses.detach()
    B = poses.shape[0]
    root, joints = poses[:, :ROOT_DIMS], poses[:, ROOT_DIMS:]
    with torch.no_grad():
        state = hand.forward(poses)
    pts = state.surface_points.double().cpu().numpy()
    parts = hand.surface_parts.cpu().numpy()
    targets = np.zeros_like(pts)
    mask = np.zeros(pts.shape[:2], dtype=bool)
    for b in range(B):
        q = geometry.query(pts[b], max_distance=max(select, 0.0) + 0.01)
        d = np.where(np.isfinite(q.distance), q.distance, np.inf)
        to_closest = q.closest - pts[b]
        dist = np.linalg.norm(to_closest, axis=1, keepdims=True)
        u = np.where((q.distance > 1e-4)[:, None], to_closest / np.maximum(dist, 1e-12), -q.normal)
        u = np.nan_to_num(u)
        for part in np.unique(parts[parts >= 0]):
            idx = np.nonzero(parts == part)[0]
            k = idx[np.argmin(d[idx])]
            if d[k] < select:
                mask[b, k] = True
                targets[b, k] = pts[b, k] + push * u[k]
    selected = mask.sum(axis=1)
    if not selected.any():
        return SqueezeResult(joints.clone(), selected.tolist(), [0.0] * B)
    m = torch.as_tensor(mask, device=poses.device)
    tgt = torch.as_tensor(targets, dtype=poses.dtype, device=poses.device)
    q = joints.clone().requires_grad_(True)
    with torch.enable_grad():
        st = hand.forward(torch.cat([root, q], dim=1))
        energy = (((st.surface_points - tgt) ** 2).sum(-1) * m.to(poses.dtype)).sum()
        (grad,) = torch.autograd.grad(energy, q)
    grad = grad * finger_joint_mask(hand, poses).to(grad.dtype)
    with torch.no_grad():
        out = hand.clamp_joints(joints - gain * grad)
        moved = hand.forward(torch.cat([root, out], dim=1)).surface_points
        motion = ((moved - state.surface_points).norm(dim=-1) * m).sum(1) / m.sum(1).clamp_min(1)
    return SqueezeResult(out, selected.tolist(), motion.tolist())
