"""Reference pinch grasps of a box, for checking simulators (tests, benchmarks, demos).

:func:`pinch_grasp` builds, for any :class:`~cmt_core.hands.model.HandModel`, a grasp in which
two opposing fingertips squeeze an axis-aligned box centred at the origin across its x
faces. It talks to the hand only through ``forward``, fingertips and part labels:

1. pick two fingertips: the thumb (canonical part 15) and the index (part 3) when the hand
   has both, else the thumb and the fingertip farthest from it, else the two fingertips
   farthest apart at the open pose;
2. three starts, optimised together as a batch: the open pose, and the joints pre-shaped
   (a few Adam steps) until the two fingertips are one, or two, box widths apart; each start
   is placed so the midpoint of the fingertips is at the box centre and the line between
   them runs along x;
3. close: a short projected-gradient optimisation (Adam, joints clamped to their limits)
   of root and joints that brings the nearest surface sample of each fingertip's part to
   the centre of its box face (x = +h for the first tip, −h for the second) while pushing
   every hand surface sample out of the box (the box's exact signed distance) and every
   box surface sample out of the hand (``hand.signed_distance``: no box edge poking into a
   phalanx); the best
   iterate is kept (score: largest gap + penetration + how far each contact lies from its
   face, or within 4 mm of that face's edges), and the loop stops once that is below 0.2 mm
   or has not improved for 60 steps;
4. close until contact: Gauss–Newton steps on the finger joints (joints that do not move
   the palm) shrink the remaining gaps of the two pinching parts to 0.1 mm, stopping before
   hand and box overlap 1.5 mm (a box edge into a phalanx counts: between sparse surface
   samples the collision primitive reaches the box first).

The result touches the box (gap and penetration are reported, metres) but does not press
on it; the simulators' squeeze supplies the force.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from ..hands.model import ROOT_DIMS
from ..rotations import matrix_to_rot6d
from ..sim.protocols import rotation_taking

THUMB_DISTAL, INDEX_DISTAL = 15, 3
BOX_SAMPLES = 16  #: per edge of the grid of box surface points tested against the hand
NEAR_HAND = 0.008  #: m; box samples farther than this from every hand sample are not tested
CLOSE_DEPTH = 0.0015  #: m; closing stops before hand and box overlap this deep
PATIENCE = 60  #: steps without a 0.01 mm gain in the best score before stopping
TOLERANCE = 2e-4  #: m; stop once gaps, penetration and face errors add up to less
FACE_MARGIN = 0.004  #: m; each contact at least this far inside its face's edges


@dataclass
class PinchGrasp:
    pose: Tensor  #: (1, 9 + D) in the box frame
    fingertips: tuple[str, str]  #: the two pinching fingertips
    gaps: tuple[float, float]  #: m, signed distance of each pinching part's nearest sample
    penetration: float  #: m, deeper of: hand samples inside the box, box samples inside the hand
    face_error: float  #: m, how far the two contacts are from their faces' inner regions


def box_signed_distance(points: Tensor, half: Tensor) -> Tensor:
    """Exact signed distance (positive outside) of (..., 3) points to a centred box."""
    q = points.abs() - half
    outside = q.clamp_min(0).norm(dim=-1)
    inside = q.max(dim=-1).values.clamp_max(0)
    return outside + inside


def _pick_fingertips(hand, tips: Tensor) -> tuple[int, int]:
    parts = hand.fingertip_parts.tolist()
    F = len(parts)
    if F < 2:
        raise ValueError(f"{hand.name}: a pinch needs two fingertips, the hand has {F}")
    if THUMB_DISTAL in parts:
        a = parts.index(THUMB_DISTAL)
        if INDEX_DISTAL in parts:
            return a, parts.index(INDEX_DISTAL)
        d = (tips - tips[a]).norm(dim=-1)
        return a, int(d.argmax())
    d = torch.cdist(tips, tips)
    flat = int(d.argmax())
    return flat // F, flat % F


def _preshape(hand, a: int, b: int, width: float, steps: int = 40) -> Tensor:
    """(1, D) joints, near the open pose, with fingertips ``a`` and ``b`` ``width`` apart."""
    joints = hand.open_joints.clone()[None].requires_grad_(True)
    opt = torch.optim.Adam([joints], lr=2e-2)
    q_open = hand.open_joints[None]
    for _ in range(steps):
        opt.zero_grad()
        tips = hand.forward(hand.make_pose(joints=joints)).fingertips[0]
        e = ((tips[a] - tips[b]).norm() - width) ** 2 / 1e-4 + 1e-3 * ((joints - q_open) ** 2).sum()
        e.backward()
        opt.step()
        with torch.no_grad():
            joints.copy_(hand.clamp_joints(joints))
    return joints.detach()


def pinch_grasp(hand, half_extent: float | tuple[float, float, float] = 0.0175, *, steps: int = 250) -> PinchGrasp:
    """A two-fingertip pinch of the box ``|x_i| ≤ half_extent_i`` (metres), see the module doc."""
    kw = dict(dtype=hand.dtype, device=hand.device)
    half = torch.as_tensor(np.broadcast_to(np.asarray(half_extent, dtype=np.float64), (3,)).copy(), **kw)
    with torch.no_grad():
        open_state = hand.forward(hand.make_pose(batch_size=1))
    a, b = _pick_fingertips(hand, open_state.fingertips[0])
    part_a, part_b = int(hand.fingertip_parts[a]), int(hand.fingertip_parts[b])
    if part_a == part_b:
        raise ValueError(f"{hand.name}: fingertips {a} and {b} share a part; cannot tell their surfaces apart")

    # starts: the open hand, and the hand pre-shaped to one and to two box widths
    width = float(2 * half[0])
    starts = [hand.open_joints[None], _preshape(hand, a, b, width), _preshape(hand, a, b, 2 * width)]
    q0 = torch.cat(starts)  # (S, D)
    with torch.no_grad():
        tips = hand.forward(hand.make_pose(joints=q0)).fingertips  # (S, F, 3)
    Rs, ts = [], []
    for s in range(q0.shape[0]):
        axis = (tips[s, a] - tips[s, b]).double().cpu().numpy()
        R = torch.as_tensor(rotation_taking(axis, np.array([1.0, 0, 0])), **kw)
        Rs.append(R)
        ts.append(-(R @ (0.5 * (tips[s, a] + tips[s, b]))))
    trans = torch.stack(ts).clone().requires_grad_(True)
    rot6 = matrix_to_rot6d(torch.stack(Rs)).clone().requires_grad_(True)
    joints = q0.clone().requires_grad_(True)
    opt = torch.optim.Adam(
        [{"params": [trans], "lr": 1e-3}, {"params": [rot6], "lr": 1e-2}, {"params": [joints], "lr": 2e-2}]
    )
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=steps, eta_min=0.0)
    box_points = torch.as_tensor(_box_surface(half.cpu().numpy()), **kw)
    idx_a = torch.nonzero(hand.surface_parts == part_a).flatten()
    idx_b = torch.nonzero(hand.surface_parts == part_b).flatten()
    target_a = torch.stack([half[0], half.new_zeros(()), half.new_zeros(())])
    S = q0.shape[0]
    best = torch.full((S,), float("inf"), dtype=torch.float64)
    best_pose = torch.zeros(S, hand.pose_dim, **kw)
    best_facts = torch.zeros(S, 4, dtype=torch.float64)
    rows = torch.arange(S)
    best_seen, last_gain = float("inf"), 0
    for step in range(steps + 1):
        opt.zero_grad()
        pose = torch.cat([trans, rot6, joints], dim=1)
        st = hand.forward(pose)
        pts = st.surface_points  # (S, P, 3)
        sd = box_signed_distance(pts, half)  # (S, P)
        ia, ib = sd[:, idx_a].argmin(1), sd[:, idx_b].argmin(1)
        gap_a, gap_b = sd[rows, idx_a[ia]], sd[rows, idx_b[ib]]
        cp_a, cp_b = pts[rows, idx_a[ia]], pts[rows, idx_b[ib]]
        pen = torch.relu(-sd)
        with torch.no_grad():  # only box samples near the hand can be inside it
            close = pts.detach()[sd.detach() < NEAR_HAND]  # hand samples near the box, all starts
            near = (torch.cdist(box_points, close).amin(1) < NEAR_HAND) if close.shape[0] else torch.zeros_like(box_points[:, 0], dtype=torch.bool)
        probe = box_points[near] if bool(near.any()) else box_points[:1]
        pen_box = torch.relu(-hand.signed_distance(st, probe[None].expand(S, -1, -1)))  # box edges into the hand
        # contacts on the intended faces, at least FACE_MARGIN inside their edges
        off_face = (cp_a[:, 0] - half[0]).abs() + (cp_b[:, 0] + half[0]).abs()
        inner = half[1:] - FACE_MARGIN
        off_centre = torch.relu(cp_a[:, 1:].abs() - inner).sum(1) + torch.relu(cp_b[:, 1:].abs() - inner).sum(1)
        deepest = torch.maximum(pen.amax(1), pen_box.amax(1))
        with torch.no_grad():  # keep each start's best iterate: Adam may oscillate near contact
            score = (torch.maximum(gap_a.abs(), gap_b.abs()) + deepest + off_face + off_centre).double().cpu()
            better = score < best
            best = torch.where(better, score, best)
            best_pose[better] = pose.detach()[better]
            facts = torch.stack([gap_a, gap_b, deepest, off_face + off_centre], 1).double().cpu()
            best_facts[better] = facts[better]
            if float(best.min()) < best_seen - 1e-5:
                best_seen, last_gain = float(best.min()), step
        if step == steps or best_seen < TOLERANCE or step - last_gain > PATIENCE:
            break
        e_touch = gap_a**2 + gap_b**2
        e_centre = (pts[:, idx_a] - target_a).norm(dim=-1).amin(1) ** 2 + (pts[:, idx_b] + target_a).norm(dim=-1).amin(1) ** 2
        e_pen = (pen**2).sum(1) + (pen_box**2).sum(1)
        e_reg = ((joints - hand.open_joints[None]) ** 2).sum(1)
        energy = (10.0 * e_touch + 3.0 * e_centre + 100.0 * e_pen + 1e-4 * e_reg).sum()
        energy.backward()
        opt.step()
        sched.step()
        with torch.no_grad():
            joints.copy_(hand.clamp_joints(joints))
    k = int(best.argmin())
    pose, facts = _close_until_contact(hand, best_pose[k : k + 1].clone(), half, idx_a, idx_b, box_points)
    gap_a, gap_b, pen = facts
    names = hand.fingertip_names
    return PinchGrasp(pose=pose, fingertips=(names[a], names[b]), gaps=(gap_a, gap_b), penetration=pen, face_error=float(best_facts[k, 3]))


def _close_until_contact(hand, pose: Tensor, half: Tensor, idx_a: Tensor, idx_b: Tensor, box_points: Tensor, iters: int = 10):
    """Close the finger joints (those that do not move the palm) until both pinching parts
    touch: Gauss–Newton steps on relu(gap_a) + relu(gap_b), stopping at 0.1 mm or when a
    step would make hand and box overlap more than ``CLOSE_DEPTH``."""
    from ..sim.squeeze import finger_joint_mask

    fingers = finger_joint_mask(hand, pose).to(pose.dtype)

    def facts(p):
        with torch.no_grad():
            st = hand.forward(p)
            sd = box_signed_distance(st.surface_points[0], half)
            pen_box = torch.relu(-hand.signed_distance(st, box_points[None])[0]).max()
            return float(sd[idx_a].min()), float(sd[idx_b].min()), float(torch.maximum(torch.relu(-sd).max(), pen_box))

    current = facts(pose)
    for _ in range(iters):
        if max(current[0], current[1]) < 1e-4:
            break
        q = pose[:, ROOT_DIMS:].clone().requires_grad_(True)
        sd = box_signed_distance(hand.forward(torch.cat([pose[:, :ROOT_DIMS], q], 1)).surface_points[0], half)
        f = torch.relu(sd[idx_a].min()) + torch.relu(sd[idx_b].min())
        (g,) = torch.autograd.grad(f, q)
        g = g * fingers
        if float(g.norm()) < 1e-9:
            break
        step = -(f.detach() / (g**2).sum()) * g
        for scale in (1.0, 0.5, 0.25):  # the largest step that closes without digging in
            trial = torch.cat([pose[:, :ROOT_DIMS], hand.clamp_joints(pose[:, ROOT_DIMS:] + scale * step)], 1)
            new = facts(trial)
            if new[2] <= max(CLOSE_DEPTH, current[2]) and max(new[0], new[1]) < max(current[0], current[1]) - 1e-5:
                break
        else:
            break
        pose, current = trial, new
    return pose, current


def _box_surface(half: np.ndarray, n: int = BOX_SAMPLES) -> np.ndarray:
    """(6 n², 3) a regular grid of points on each face of the box (edges included)."""
    u = np.linspace(-1.0, 1.0, n)
    a, b = np.meshgrid(u, u, indexing="ij")
    a, b = a.ravel(), b.ravel()
    faces = []
    for axis in range(3):
        i, j = [k for k in range(3) if k != axis]
        for sign in (-1.0, 1.0):
            p = np.zeros((a.size, 3))
            p[:, axis] = sign
            p[:, i], p[:, j] = a, b
            faces.append(p * half)
    return np.concatenate(faces)


def box_mesh(half_extent: float | tuple[float, float, float] = 0.0175):
    """The trimesh box matching :func:`pinch_grasp` (centred, axis-aligned, metres)."""
    import trimesh

    half = np.broadcast_to(np.asarray(half_extent, dtype=np.float64), (3,))
    return trimesh.creation.box(extents=2 * half)


def perturb_poses(hand, pose: Tensor, count: int, *, translation: float = 0.005, rotation: float = 0.1, joints: float = 0.1, seed: int = 0) -> Tensor:
    """(count, 9 + D) random perturbations of a (1, 9 + D) pose (benchmarks).

    Root translation noise N(0, translation²) per axis (m), root rotation by an axis-angle
    N(0, rotation²) (rad), joint noise N(0, joints²) (rad) clamped to the limits.
    """
    from ..rotations import axis_angle_to_matrix

    g = torch.Generator().manual_seed(seed)
    t, R, q = hand.split_pose(pose.detach().cpu().to(hand.dtype))
    dt = translation * torch.randn(count, 3, generator=g, dtype=hand.dtype)
    dR = axis_angle_to_matrix(rotation * torch.randn(count, 3, generator=g, dtype=hand.dtype))
    dq = joints * torch.randn(count, hand.num_joints, generator=g, dtype=hand.dtype)
    qs = hand.clamp_joints((q + dq).to(hand.device))
    return hand.make_pose((t + dt).to(hand.device), (dR @ R).to(hand.device), qs)
