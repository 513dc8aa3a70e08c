"""MANO's 16-joint tree: names, parents, the kinematic chain and anatomical joint limits.

Both MANO backends (the official model file and the built-in articulated hand) share this
module, so one 45-D joint vector means the same rotations in both.

**Joint tree** (MANO's own order; joint i drives canonical part i of :mod:`cmt_core.parts`)::

    0 wrist (palm)
    1-3 index    4-6 middle    7-9 little (MANO/smplx: "pinky")    10-12 ring    13-15 thumb

**Frames.** Everything is expressed in MANO's model frame of the *right* hand, whose rest
pose (all joint rotations zero) is a flat hand. Read from the MANO template's regressed
joints (wrist at x ≈ +0.096 m, index MCP at x ≈ +0.008 m, index tip at x ≈ -0.071 m,
thumb at +z): fingers point along **-x**, the thumb side (radial) is **+z**, and the palm
faces **-y**. cmt's root frame is this frame translated so that the wrist joint is at the
origin. Every joint frame is aligned with the root frame at rest (MANO's rest rotations are
the identity), and joint i's rotation R(axis-angle) acts in its parent's frame at the
joint's location::

    G_0 = [I | J_0],    G_i = G_parent(i) · [R_i | J_i - J_parent(i)]

For the four fingers a positive **z** component therefore flexes (curls towards the palm),
**y** spreads (positive = towards the thumb side) and **x** twists about the bone; the
thumb's axes are oblique (see :func:`anatomical_frames`).

**Joint names** (D = 45): ``index1_x, index1_y, index1_z, index2_x, ... thumb3_z``: the
three axis-angle components of MANO joints 1..15, in MANO's order.

**Limits** are per axis-angle component, derived from published active ranges of motion
(see :data:`ROM_DEG`), mapped through each joint's anatomical axes and widened.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import Tensor

#: the 16 MANO joints, in MANO order (joint i ↔ canonical part i)
MANO_JOINT_NAMES: tuple[str, ...] = (
    "wrist",
    "index1", "index2", "index3",
    "middle1", "middle2", "middle3",
    "little1", "little2", "little3",
    "ring1", "ring2", "ring3",
    "thumb1", "thumb2", "thumb3",
)
#: parent of each joint (MANO's kintree_table row 0, root = -1)
MANO_PARENTS: tuple[int, ...] = (-1, 0, 1, 2, 0, 4, 5, 0, 7, 8, 0, 10, 11, 0, 13, 14)
NUM_MANO_JOINTS = 16

#: fingers in MANO order, with their three joints (proximal → distal)
FINGERS: tuple[str, ...] = ("index", "middle", "little", "ring", "thumb")
FINGER_JOINTS: dict[str, tuple[int, int, int]] = {
    "index": (1, 2, 3),
    "middle": (4, 5, 6),
    "little": (7, 8, 9),
    "ring": (10, 11, 12),
    "thumb": (13, 14, 15),
}

#: D = 45 joint names: axis-angle components of joints 1..15
JOINT_NAMES: tuple[str, ...] = tuple(f"{j}_{a}" for j in MANO_JOINT_NAMES[1:] for a in "xyz")
#: K = 21 keypoints: the 16 joints, then the 5 fingertips (MANO finger order)
FINGERTIP_NAMES: tuple[str, ...] = tuple(f"{f}_tip" for f in FINGERS)
KEYPOINT_NAMES: tuple[str, ...] = MANO_JOINT_NAMES + FINGERTIP_NAMES
#: canonical part of each fingertip (the distal part of its finger)
FINGERTIP_PARTS: tuple[int, ...] = tuple(FINGER_JOINTS[f][2] for f in FINGERS)

# ---------------------------------------------------------------------------------- ROM
#: Active range of motion, degrees, per joint class: (flexion lo, hi), (abduction lo, hi),
#: (twist lo, hi) about each joint's anatomical axes (:func:`anatomical_frames`).
#: Sources: American Academy of Orthopaedic Surgeons, *Joint Motion: Method of Measuring
#: and Recording* (1965) — finger MCP flexion 90°, hyperextension 45°; PIP flexion 100°;
#: DIP flexion 90°, hyperextension ~10°; thumb CMC flexion 15°/extension 20°/abduction 70°;
#: thumb MCP flexion 50°; thumb IP flexion 80°, hyperextension 20° — and Hume et al.,
#: "Functional range of motion of the joints of the hand", J Hand Surg Am 15(2):240-243
#: (1990). Finger MCP ab/adduction ±20-30° and small passive axial rotations follow
#: standard clinical texts. The values below are deliberately generous (≈10-15° beyond
#: the norms, and wide twist/abduction where the clinical axes only roughly match MANO's
#: axis-angle components), because grasp data (MANO fits of real hands) exceed clinical
#: active norms; they are finite so optimisation and sampling stay anatomical.
ROM_DEG: dict[str, tuple[tuple[float, float], tuple[float, float], tuple[float, float]]] = {
    "mcp": ((-45.0, 100.0), (-30.0, 30.0), (-20.0, 20.0)),
    "pip": ((-10.0, 115.0), (-10.0, 10.0), (-10.0, 10.0)),
    "dip": ((-20.0, 95.0), (-10.0, 10.0), (-10.0, 10.0)),
    "thumb_cmc": ((-30.0, 60.0), (-30.0, 60.0), (-30.0, 30.0)),
    "thumb_mcp": ((-15.0, 75.0), (-20.0, 20.0), (-20.0, 20.0)),
    "thumb_ip": ((-30.0, 95.0), (-10.0, 10.0), (-10.0, 10.0)),
}
#: extra width (radians) added on both sides of every component's range
LIMIT_MARGIN = 0.1
#: the thumb's pad faces partly towards the fingers: its flexion direction is the palm
#: normal turned this far about the thumb's bone, towards the ulnar side
THUMB_PRONATION_DEG = 45.0
#: open (pre-grasp) pose: flexion (radians) per joint class, about the flexion axis, and
#: the thumb's CMC abduction out of the palm plane
OPEN_FLEX: dict[str, float] = {
    "mcp": 0.20, "pip": 0.20, "dip": 0.10, "thumb_cmc": 0.15, "thumb_mcp": 0.10, "thumb_ip": 0.10,
}
OPEN_THUMB_ABDUCTION = 0.30


def joint_class(joint: int) -> str:
    """ROM class (a key of :data:`ROM_DEG`) of MANO joint 1..15."""
    if not 1 <= joint <= 15:
        raise ValueError(f"MANO joint {joint} has no rotation limits (joints 1..15 rotate)")
    level = (joint - 1) % 3
    if joint >= 13:
        return ("thumb_cmc", "thumb_mcp", "thumb_ip")[level]
    return ("mcp", "pip", "dip")[level]


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v)
    if n < 1e-12:
        raise ValueError("degenerate hand geometry: zero-length direction")
    return v / n


def _child_point(joint: int, rest_joints: np.ndarray, tips: np.ndarray) -> np.ndarray:
    for f in FINGERS:
        chain = FINGER_JOINTS[f]
        if joint in chain:
            k = chain.index(joint)
            return rest_joints[chain[k + 1]] if k < 2 else tips[FINGERS.index(f)]
    raise ValueError(f"joint {joint} is not a finger joint")


def palm_normal(rest_joints: np.ndarray) -> np.ndarray:
    """(16, 3) rest joints of a right hand → (3,) unit normal out of the palm."""
    radial = rest_joints[1] - rest_joints[7]  # little MCP → index MCP
    finger = rest_joints[4] - rest_joints[0]  # wrist → middle MCP
    return _unit(np.cross(radial, finger))


def anatomical_frames(rest_joints: np.ndarray, tips: np.ndarray) -> np.ndarray:
    """Anatomical axes of joints 1..15 in the rest frame: (15, 3, 3), rows flex, abd, twist.

    ``twist`` d is the bone direction (joint → next joint or tip); ``n`` the palm normal
    made orthogonal to d (for the thumb, turned by :data:`THUMB_PRONATION_DEG` towards the
    fingers); ``flex = d × n`` (a positive rotation curls the bone towards n) and
    ``abd = -n`` (a positive rotation moves the bone towards the thumb side for fingers).
    """
    rest_joints = np.asarray(rest_joints, np.float64)
    tips = np.asarray(tips, np.float64)
    n_palm = palm_normal(rest_joints)
    out = np.zeros((15, 3, 3))
    for j in range(1, 16):
        d = _unit(_child_point(j, rest_joints, tips) - rest_joints[j])
        n = _unit(n_palm - d * (n_palm @ d))
        if j >= 13:
            ulnar = -np.cross(d, n)  # towards the fingers
            a = math.radians(THUMB_PRONATION_DEG)
            n = _unit(math.cos(a) * n + math.sin(a) * ulnar)
        out[j - 1] = np.stack([np.cross(d, n), -n, d])
    return out


def joint_limits(rest_joints: np.ndarray, tips: np.ndarray) -> np.ndarray:
    """(2, 45) [lower, upper] per axis-angle component (radians).

    The anatomical box of :data:`ROM_DEG` (flex, abd, twist ranges) is mapped through each
    joint's anatomical axes; its bounding box in axis-angle components, widened by
    :data:`LIMIT_MARGIN`, is the limit. (Exact for single-axis motions; a generous
    envelope for combined ones.)
    """
    frames = anatomical_frames(rest_joints, tips)
    lo = np.zeros(45)
    hi = np.zeros(45)
    for j in range(1, 16):
        rng = np.radians(np.asarray(ROM_DEG[joint_class(j)]))  # (3 axes, 2)
        axes = frames[j - 1]  # (3 axes, 3 components)
        ends = rng[:, :, None] * axes[:, None, :]  # (axis, lo/hi, comp)
        lo[3 * (j - 1): 3 * j] = ends.min(axis=1).sum(axis=0) - LIMIT_MARGIN
        hi[3 * (j - 1): 3 * j] = ends.max(axis=1).sum(axis=0) + LIMIT_MARGIN
    return np.stack([np.clip(lo, -math.pi, math.pi), np.clip(hi, -math.pi, math.pi)])


def open_joint_values(rest_joints: np.ndarray, tips: np.ndarray) -> np.ndarray:
    """(45,) open pose: every joint slightly flexed, the thumb a little out of the palm."""
    frames = anatomical_frames(rest_joints, tips)
    out = np.zeros(45)
    for j in range(1, 16):
        flex, abd, _ = frames[j - 1]
        aa = OPEN_FLEX[joint_class(j)] * flex
        if j == 13:
            aa = aa + OPEN_THUMB_ABDUCTION * abd
        out[3 * (j - 1): 3 * j] = aa
    return out


# ---------------------------------------------------------------------------- kinematics
def _chain_levels() -> list[tuple[Tensor, Tensor, Tensor]]:
    """MANO's tree by depth: for each level below the wrist, (joints, their parents, the
    parents' positions within the previous level), so a level is one batched product."""
    depth = [0] * NUM_MANO_JOINTS
    for i in range(1, NUM_MANO_JOINTS):
        depth[i] = depth[MANO_PARENTS[i]] + 1
    levels: list[list[int]] = [[0]]
    for d in range(1, max(depth) + 1):
        levels.append([i for i in range(NUM_MANO_JOINTS) if depth[i] == d])
    return [
        (
            torch.tensor(level),
            torch.tensor([MANO_PARENTS[i] for i in level]),
            torch.tensor([levels[d - 1].index(MANO_PARENTS[i]) for i in level]),
        )
        for d, level in enumerate(levels) if d > 0
    ]


_LEVELS = _chain_levels()
#: position of each joint in the depth-ordered concatenation of the levels
_LEVEL_ORDER = torch.argsort(torch.cat([torch.tensor([0])] + [joints for joints, _, _ in _LEVELS]))


def chain_transforms(
    rotations: Tensor, rest_joints: Tensor, root_rotation: Tensor | None = None, root_translation: Tensor | None = None
) -> Tensor:
    """MANO's kinematic chain (differentiable, batched), one product per tree level.

    rotations: (B, 15, 3, 3) local rotations of joints 1..15; rest_joints: (16, 3) or
    (B, 16, 3) joint locations at rest. Returns G: (B, 16, 4, 4), ``G_0 = [I | J_0]``,
    ``G_i = G_parent · [R_i | J_i − J_parent]`` (joint frames at rest are axis-aligned).
    With ``root_rotation`` (B, 3, 3) and/or ``root_translation`` (B, 3) the frames are
    those of ``[root_rotation | root_translation] · G`` (identity and zero where omitted;
    the root is folded into the wrist's frame instead of multiplying all 16 frames after).
    """
    b = rotations.shape[0]
    kw = dict(dtype=rotations.dtype, device=rotations.device)
    J = rest_joints if rest_joints.ndim == 3 else rest_joints[None].expand(b, -1, -1)
    if root_rotation is None:
        R = torch.eye(3, **kw).expand(b, 1, 3, 3)
        t = J[:, :1]
    else:
        R = root_rotation[:, None]
        t = (root_rotation @ J[:, 0, :, None])[:, None, :, 0]
    if root_translation is not None:
        t = t + root_translation[:, None]
    Rs, ts = [R], [t]
    dev = rotations.device
    for joints, parents, parent_pos in _LEVELS:
        Rp, tp = R[:, parent_pos.to(dev)], t[:, parent_pos.to(dev)]
        offset = J[:, joints.to(dev)] - J[:, parents.to(dev)]  # (B, n, 3)
        t = tp + (Rp @ offset[..., None])[..., 0]
        R = Rp @ rotations[:, (joints - 1).to(dev)]
        Rs.append(R)
        ts.append(t)
    order = _LEVEL_ORDER.to(rotations.device)
    R = torch.cat(Rs, dim=1)[:, order]
    t = torch.cat(ts, dim=1)[:, order]
    bottom = torch.tensor([0, 0, 0, 1], **kw).expand(b, NUM_MANO_JOINTS, 1, 4)
    return torch.cat([torch.cat([R, t[..., None]], dim=-1), bottom], dim=-2)


def subtree(joint: int) -> list[int]:
    """``joint`` and all its descendants in MANO's tree."""
    out = [joint]
    for i in range(NUM_MANO_JOINTS):
        if MANO_PARENTS[i] in out and i not in out:
            out.append(i)
    return out
