"""URDF export of the built-in MANO hand (for physics simulators such as SAPIEN).

URDF joints have one axis, so each MANO joint i (a free 3-D rotation, axis-angle in the
pose) becomes a chain of three revolute joints about the parent's x, y and z axes::

    parent ──<i>_rx (origin = J_i − J_parent, axis x)── <i>_rx_link
           ──<i>_ry (axis y)── <i>_ry_link ──<i>_rz (axis z)── <i>

so the link's rotation is Rx(a)·Ry(b)·Rz(c): intrinsic X-Y-Z Euler angles. The dummy links
``<i>_rx_link`` / ``<i>_ry_link`` carry a tiny mass and no geometry. A simulator must drive
these joints with :func:`axis_angle_to_euler_targets` (the Euler angles of each joint's
rotation), not with the 45 axis-angle components. Euler angles are singular at b = ±90°;
the MANO limits keep b well inside that (see the exported limits).

Collision and visual geometry are URDF primitives: the palm box, and every capsule as a
cylinder plus two end spheres (URDF has no capsule). Masses assume 1000 kg/m³.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import torch
from torch import Tensor

from cmt_core.rotations import axis_angle_to_matrix

from .skeleton import MANO_JOINT_NAMES, MANO_PARENTS

DENSITY = 1000.0  #: kg/m³ for link masses
DUMMY_MASS = 1e-4  #: kg, the links between the three revolute joints of a MANO joint
EULER_LIMIT_MARGIN = 0.1  #: rad added around the sampled Euler range of each joint
URDF_FILE = "mano_builtin.urdf"


def urdf_joint_names() -> list[str]:
    """The 45 revolute joints of the exported URDF, in MANO joint order (x, y, z each)."""
    return [f"{j}_r{a}" for j in MANO_JOINT_NAMES[1:] for a in "xyz"]


# ------------------------------------------------------------------------ Euler angles
def matrix_to_euler_xyz(m: Tensor) -> Tensor:
    """(..., 3, 3) → (..., 3) intrinsic X-Y-Z Euler angles (a, b, c): m = Rx(a) Ry(b) Rz(c)."""
    b = torch.asin(m[..., 0, 2].clamp(-1.0, 1.0))
    a = torch.atan2(-m[..., 1, 2], m[..., 2, 2])
    c = torch.atan2(-m[..., 0, 1], m[..., 0, 0])
    return torch.stack([a, b, c], dim=-1)


def euler_xyz_to_matrix(e: Tensor) -> Tensor:
    """(..., 3) intrinsic X-Y-Z Euler angles → (..., 3, 3) = Rx(a) Ry(b) Rz(c)."""
    eye = torch.eye(3, dtype=e.dtype, device=e.device)
    out = None
    for k in range(3):
        axis = eye[k].expand(e.shape[:-1] + (3,)) * e[..., k: k + 1]
        r = axis_angle_to_matrix(axis)
        out = r if out is None else out @ r
    return out


def axis_angle_to_euler_targets(joints: Tensor) -> dict[str, Tensor]:
    """(B, 45) MANO axis-angle joint values → ``{URDF joint name: (B,) radians}``.

    The exported URDF reproduces the hand's link transforms when its joints take these
    values (tested against the hand's own kinematics).
    """
    joints = torch.as_tensor(joints)
    if joints.ndim == 1:
        joints = joints[None]
    if joints.shape[-1] != 45:
        raise ValueError(f"expected (B, 45) MANO joint values, got {tuple(joints.shape)}")
    euler = matrix_to_euler_xyz(axis_angle_to_matrix(joints.reshape(-1, 15, 3)))  # (B, 15, 3)
    names = urdf_joint_names()
    flat = euler.reshape(-1, 45)
    return {n: flat[:, i] for i, n in enumerate(names)}


def euler_limits(joint_limits: Tensor, samples: int = 4096, seed: int = 0) -> np.ndarray:
    """(2, 45) axis-angle limits → (2, 45) Euler-angle limits covering the whole box.

    Sampled (box corners + uniform samples), widened by :data:`EULER_LIMIT_MARGIN`.
    """
    lim = joint_limits.detach().double().cpu()
    lo, hi = lim[0].reshape(15, 3), lim[1].reshape(15, 3)
    gen = torch.Generator().manual_seed(seed)
    u = torch.rand(samples, 15, 3, generator=gen, dtype=torch.float64)
    corners = torch.tensor([[(c >> k) & 1 for k in range(3)] for c in range(8)], dtype=torch.float64)
    u = torch.cat([u, corners[:, None, :].expand(8, 15, 3), torch.full((1, 15, 3), 0.5, dtype=torch.float64)])
    aa = lo + u * (hi - lo)
    e = matrix_to_euler_xyz(axis_angle_to_matrix(aa))  # (S, 15, 3)
    elo = (e.min(dim=0).values - EULER_LIMIT_MARGIN).clamp(-math.pi, math.pi)
    ehi = (e.max(dim=0).values + EULER_LIMIT_MARGIN).clamp(-math.pi, math.pi)
    return np.stack([elo.reshape(45).numpy(), ehi.reshape(45).numpy()])


# ------------------------------------------------------------------------------ XML
def _fmt(values) -> str:
    return " ".join(f"{float(v):.9g}" for v in values)


def matrix_to_rpy(R: np.ndarray) -> tuple[float, float, float]:
    """URDF's fixed-axis roll-pitch-yaw of a rotation: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    sp = -R[2, 0]
    pitch = math.asin(max(-1.0, min(1.0, sp)))
    if abs(sp) < 1 - 1e-9:
        roll = math.atan2(R[2, 1], R[2, 2])
        yaw = math.atan2(R[1, 0], R[0, 0])
    else:  # gimbal lock: put everything into yaw
        roll = 0.0
        yaw = math.atan2(-R[0, 1], R[1, 1])
    return roll, pitch, yaw


def _origin(parent: ET.Element, T: np.ndarray) -> None:
    ET.SubElement(parent, "origin", xyz=_fmt(T[:3, 3]), rpy=_fmt(matrix_to_rpy(T[:3, :3])))


def _inertial(link: ET.Element, mass: float, T: np.ndarray, diag: tuple[float, float, float]) -> None:
    inertial = ET.SubElement(link, "inertial")
    _origin(inertial, T)
    ET.SubElement(inertial, "mass", value=f"{mass:.9g}")
    ET.SubElement(inertial, "inertia", ixx=f"{diag[0]:.9g}", ixy="0", ixz="0", iyy=f"{diag[1]:.9g}", iyz="0", izz=f"{diag[2]:.9g}")


def _shape(link: ET.Element, kind: str, T: np.ndarray, **attrs) -> None:
    for tag in ("visual", "collision"):
        el = ET.SubElement(link, tag)
        _origin(el, T)
        geom = ET.SubElement(ET.SubElement(el, "geometry"), kind)
        for k, v in attrs.items():
            geom.set(k, v)


def _add_primitive(link: ET.Element, prim) -> tuple[float, np.ndarray, tuple[float, float, float]]:
    """Write one primitive's visual + collision; return (mass, inertial frame, diagonal inertia)."""
    T = prim.origin_matrix()
    a, b, c = prim.dims
    if prim.kind == "box":
        _shape(link, "box", T, size=_fmt((a, b, c)))
        m = DENSITY * a * b * c
        return m, T, (m * (b * b + c * c) / 12, m * (a * a + c * c) / 12, m * (a * a + b * b) / 12)
    if prim.kind == "sphere":
        _shape(link, "sphere", T, radius=f"{a:.9g}")
        m = DENSITY * 4 / 3 * math.pi * a ** 3
        i = 0.4 * m * a * a
        return m, T, (i, i, i)
    r, length = a, b
    _shape(link, "cylinder", T, radius=f"{r:.9g}", length=f"{length:.9g}")
    if prim.kind == "capsule":
        for sign in (-1.0, 1.0):
            Ts = T.copy()
            Ts[:3, 3] = T[:3, 3] + T[:3, 2] * sign * length / 2
            _shape(link, "sphere", Ts, radius=f"{r:.9g}")
    total = length + (2 * r if prim.kind == "capsule" else 0.0)
    m = DENSITY * (math.pi * r * r * length + (4 / 3 * math.pi * r ** 3 if prim.kind == "capsule" else 0.0))
    ixx = m * (3 * r * r + total * total) / 12
    return m, T, (ixx, ixx, 0.5 * m * r * r)


def build_urdf(hand) -> ET.Element:
    """The URDF tree of a :class:`~.builtin.ManoBuiltinHand` (its betas, at rest)."""
    robot = ET.Element("robot", name="mano_builtin")
    joints = hand.anatomy.joints
    link_names = hand.link_names
    by_link: dict[str, list] = {n: [] for n in link_names}
    for p in hand.primitives:
        by_link[p.link].append(p)
    for name in link_names:
        link = ET.SubElement(robot, "link", name=name)
        parts = [_add_primitive(link, p) for p in by_link[name]]
        # lump the primitives' inertias at the heaviest one's frame (adequate for grasp sims)
        mass = sum(m for m, _, _ in parts)
        _, T, _ = max(parts, key=lambda x: x[0])
        diag = tuple(sum(d[k] for _, _, d in parts) for k in range(3))
        _inertial(link, mass, T, diag)
    eul = euler_limits(hand.joint_limits)
    names = urdf_joint_names()
    for j in range(1, 16):
        parent = link_names[MANO_PARENTS[j]]
        offset = joints[j] - joints[MANO_PARENTS[j]]
        for k, axis in enumerate("xyz"):
            child = link_names[j] if axis == "z" else f"{MANO_JOINT_NAMES[j]}_r{axis}_link"
            if axis != "z":
                dummy = ET.SubElement(robot, "link", name=child)
                _inertial(dummy, DUMMY_MASS, np.eye(4), (1e-9, 1e-9, 1e-9))
            idx = 3 * (j - 1) + k
            joint = ET.SubElement(robot, "joint", name=names[idx], type="revolute")
            ET.SubElement(joint, "parent", link=parent)
            ET.SubElement(joint, "child", link=child)
            T = np.eye(4)
            if axis == "x":
                T[:3, 3] = offset
            _origin(joint, T)
            ET.SubElement(joint, "axis", xyz=_fmt(np.eye(3)[k]))
            ET.SubElement(joint, "limit", lower=f"{eul[0, idx]:.9g}", upper=f"{eul[1, idx]:.9g}", effort="10", velocity="3")
            parent = child
    return robot


def export_urdf(hand, directory: str | Path) -> Path:
    """Write ``mano_builtin.urdf`` for ``hand`` into ``directory`` (created); return its path."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    tree = ET.ElementTree(build_urdf(hand))
    ET.indent(tree, space="  ")
    path = directory / URDF_FILE
    tree.write(path, encoding="utf-8", xml_declaration=True)
    return path
