"""``mano-builtin``: an articulated human right hand with MANO's joint tree and parameters.

Used when no official MANO model file is given. Same 16 joints, same 45-D axis-angle pose,
same frames as the official model (see :mod:`.skeleton`): fingers along -x, thumb side +z,
palm facing -y, wrist joint at the root origin, every joint rotating in its parent's frame
at its rest location. Geometry is a box palm and one capsule per phalanx (the thumb's
metacarpal capsule is thick: it stands in for the thenar eminence).

**Proportions** (betas = 0, a median adult right hand, hand length 0.19 m from the wrist
joint to the middle fingertip, hand breadth 0.085 m across the metacarpal heads, palm
thickness 0.026 m): phalanx and thumb-metacarpal lengths are the mean bone lengths measured
on radiographs of 66 adults by Buryanov & Kotiuk, "Proportions of hand segments",
Int. J. Morphol. 28(3):755-758 (2010), distal phalanges plus their pulp; the palm length
(wrist → middle MCP) is the rest of the hand length. Metacarpal-head layout and finger
radii are chosen to match common adult values (MCP heads ≈ 2 cm apart, the little MCP
≈ 1.5 cm proximal of the middle one; finger breadth ≈ 17-23 mm at the joints, cf. the
anthropometric summaries of Garrett, "The adult human hand", Human Factors 13(2), 1971).

**Betas** (a simple linear model; they are *not* MANO's PCA shape coefficients, which only
the official file defines). Each is in rough standard deviations of adult variation:

====  ==================================================================================
0     overall scale: every length and radius × (1 + 0.05 β0)  (hand length SD ≈ 5 %)
1     breadth: MCP spacing, palm width and finger radii × (1 + 0.05 β1)
2     finger length: phalanges (fingers and thumb) × (1 + 0.04 β2); palm unchanged
3     palm thickness × (1 + 0.05 β3)
4-9   unused (a warning is logged when they are non-zero)
====  ==================================================================================

|β| ≤ 5 is enforced so every dimension stays positive.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
import torch
from torch import Tensor

from cmt_core.hands.articulated import ArticulatedHand, Keypoint
from cmt_core.hands.model import PalmFrame
from cmt_core.hands.primitives import Primitive, frame_z_along, primitive_origin
from cmt_core.rotations import axis_angle_to_matrix

from .common import ManoHandMixin
from .skeleton import (
    FINGER_JOINTS,
    FINGERS,
    MANO_JOINT_NAMES,
    chain_transforms,
)

logger = logging.getLogger("cmt.hands.mano")

NUM_BETAS = 10
HAND_LENGTH_M = 0.19  #: wrist joint → middle fingertip at betas = 0
HAND_BREADTH_M = 0.085  #: across the metacarpal heads
PALM_THICKNESS_M = 0.026

#: Buryanov & Kotiuk (2010) mean bone lengths, mm: proximal, middle, distal (+ pulp)
#: phalanges; for the thumb: metacarpal, proximal phalanx, distal phalanx (+ pulp), which
#: are MANO's thumb1-thumb3 segments.
SEGMENT_MM: dict[str, tuple[float, float, float]] = {
    "index": (39.8, 22.4, 15.8 + 3.8),
    "middle": (44.6, 26.3, 17.4 + 4.0),
    "little": (32.7, 18.1, 16.0 + 3.7),
    "ring": (41.4, 25.7, 17.3 + 4.0),
    "thumb": (46.2, 31.6, 21.7 + 5.7),
}
#: metacarpal heads (MCP joints): (distance along the finger axis as a fraction of the palm
#: length, lateral offset towards the thumb as a fraction of the hand breadth)
MCP_LAYOUT: dict[str, tuple[float, float]] = {
    "index": (0.96, 0.26),
    "middle": (1.00, 0.02),
    "ring": (0.95, -0.21),
    "little": (0.86, -0.42),
}
#: rest direction of each finger, degrees from -x towards the thumb (+z); the MANO
#: template itself is more splayed (its little finger ≈ 35°)
FINGER_SPLAY_DEG: dict[str, float] = {"index": 4.0, "middle": -3.0, "ring": -9.0, "little": -18.0}
#: thumb CMC: (fraction of palm length along the finger axis, palmar offset as a fraction
#: of palm thickness, lateral offset as a fraction of hand breadth)
THUMB_CMC: tuple[float, float, float] = (0.25, 0.45, 0.30)
#: thumb segment directions: (degrees from -x towards +z, degrees towards the palm, -y)
THUMB_DIRECTIONS_DEG: tuple[tuple[float, float], ...] = ((45.0, 5.0), (35.0, 8.0), (35.0, 8.0))
#: capsule radius (m) of each segment, proximal → distal
SEGMENT_RADIUS_M: dict[str, tuple[float, float, float]] = {
    "index": (0.0098, 0.0088, 0.0080),
    "middle": (0.0100, 0.0090, 0.0082),
    "little": (0.0085, 0.0076, 0.0070),
    "ring": (0.0095, 0.0085, 0.0078),
    "thumb": (0.0140, 0.0110, 0.0100),
}
#: the palm box reaches this far behind the wrist joint (× scale), like MANO's wrist rim
PALM_HEEL_M = 0.010
#: the palm box ends at this fraction of the palm length (the knuckle capsules do the rest)
PALM_FRONT = 0.90
#: MANO's mean right-hand template puts the wrist joint here (model frame, metres); used
#: only to convert MANO's transl/global_orient for the built-in hand (approximate)
MANO_TEMPLATE_WRIST_M = (0.09566993, 0.00638343, 0.00618631)

LINK_NAMES: tuple[str, ...] = ("palm",) + MANO_JOINT_NAMES[1:]


@dataclass(frozen=True)
class BuiltinAnatomy:
    """Rest geometry of the built-in hand (root frame, metres)."""

    joints: np.ndarray  #: (16, 3) joint centres, wrist at the origin
    tips: np.ndarray  #: (5, 3) fingertips, MANO finger order
    radii: np.ndarray  #: (16,) capsule radius of each link's segment (0 for the palm)
    palm_centre: np.ndarray  #: (3,) centre of the palm box
    palm_size: np.ndarray  #: (3,) full edge lengths of the palm box
    betas: np.ndarray  #: (10,)

    @property
    def hand_length(self) -> float:
        """Wrist joint → middle fingertip (m)."""
        return float(np.linalg.norm(self.tips[FINGERS.index("middle")] - self.joints[0]))

    @property
    def hand_breadth(self) -> float:
        """Palm width across the metacarpal heads (m)."""
        return float(self.palm_size[2])


def _direction(yaw_deg: float, palmar_deg: float = 0.0) -> np.ndarray:
    yaw, pitch = math.radians(yaw_deg), math.radians(palmar_deg)
    return np.array([-math.cos(yaw) * math.cos(pitch), -math.sin(pitch), math.sin(yaw) * math.cos(pitch)])


def _check_betas(betas) -> np.ndarray:
    b = np.zeros(NUM_BETAS)
    if betas is None:
        return b
    arr = np.asarray(betas, dtype=np.float64).reshape(-1)
    if arr.size > NUM_BETAS:
        raise ValueError(f"mano: at most {NUM_BETAS} betas, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"mano: betas must be finite, got {arr.tolist()}")
    b[: arr.size] = arr
    return b


def builtin_anatomy(betas: Sequence[float] | None = None) -> BuiltinAnatomy:
    """The built-in hand's rest geometry for ``betas`` (see the module docstring)."""
    b = _check_betas(betas)
    if np.any(np.abs(b[:4]) > 5):
        raise ValueError(f"mano-builtin: betas[0:4] must lie in [-5, 5], got {b[:4].tolist()}")
    if np.any(b[4:] != 0):
        logger.warning("mano-builtin: betas[4:] have no effect on the built-in hand (only the official model uses them)")
    scale = 1 + 0.05 * b[0]
    breadth = 1 + 0.05 * b[1]
    finger = 1 + 0.04 * b[2]
    thick = 1 + 0.05 * b[3]

    seg = {f: np.asarray(v) / 1000.0 * scale * (finger if f != "thumb" else np.array([1.0, finger, finger]))
           for f, v in SEGMENT_MM.items()}
    palm_len = (HAND_LENGTH_M - sum(SEGMENT_MM["middle"]) / 1000.0) * scale
    hb = HAND_BREADTH_M * scale * breadth
    th = PALM_THICKNESS_M * scale * thick
    radii_of = {f: np.asarray(v) * scale * breadth for f, v in SEGMENT_RADIUS_M.items()}

    joints = np.zeros((16, 3))
    tips = np.zeros((5, 3))
    radii = np.zeros(16)
    for fi, f in enumerate(FINGERS):
        chain = FINGER_JOINTS[f]
        if f == "thumb":
            ax, pal, lat = THUMB_CMC
            start = np.array([-ax * palm_len, -pal * th, lat * hb])
            dirs = [_direction(*d) for d in THUMB_DIRECTIONS_DEG]
        else:
            ax, lat = MCP_LAYOUT[f]
            start = np.array([-ax * palm_len, 0.0, lat * hb])
            dirs = [_direction(FINGER_SPLAY_DEG[f])] * 3
        p = start
        for k, j in enumerate(chain):
            joints[j] = p
            radii[j] = radii_of[f][k]
            p = p + seg[f][k] * dirs[k]
        tips[fi] = p

    # the palm box is one hand breadth wide, centred between the index and little MCPs
    z_mid = 0.5 * (joints[FINGER_JOINTS["index"][0], 2] + joints[FINGER_JOINTS["little"][0], 2])
    x_front = -PALM_FRONT * palm_len
    x_heel = PALM_HEEL_M * scale
    palm_centre = np.array([(x_front + x_heel) / 2, 0.0, z_mid])
    palm_size = np.array([x_heel - x_front, th, hb])
    return BuiltinAnatomy(joints, tips, radii, palm_centre, palm_size, b)


def anatomy_primitives(an: BuiltinAnatomy) -> list[Primitive]:
    """Collision primitives of the built-in hand, each in its link's frame."""
    prims = [Primitive("palm", "box", tuple(float(v) for v in an.palm_size), primitive_origin(np.eye(3), an.palm_centre))]
    for fi, f in enumerate(FINGERS):
        chain = FINGER_JOINTS[f]
        for k, j in enumerate(chain):
            start = an.joints[j]
            end = an.joints[chain[k + 1]] if k < 2 else an.tips[fi]
            d = end - start
            length = float(np.linalg.norm(d))
            d = d / length
            r = float(an.radii[j])
            if k == 2:  # the distal capsule's cap ends exactly at the fingertip
                length -= r
            centre_local = 0.5 * length * d  # link frame j sits at the joint, axis-aligned
            prims.append(Primitive(LINK_NAMES[j], "capsule", (r, length, 0.0), primitive_origin(frame_z_along(d), centre_local)))
    return prims


class ManoBuiltinHand(ManoHandMixin, ArticulatedHand):
    """MANO's kinematics on an anthropometric capsule hand (no model file needed).

    Parameters: ``betas`` (≤ 10 values, see the module docstring), ``device``, ``dtype``,
    ``surface_points`` (P, default 1024), ``name``.
    """

    backend = "mano-builtin"

    def __init__(
        self,
        *,
        betas: Sequence[float] | None = None,
        device: str | torch.device = "cpu",
        dtype: torch.dtype = torch.float32,
        surface_points: int | None = None,
        name: str = "mano",
    ):
        self._place(name, device, dtype)
        self.anatomy = builtin_anatomy(betas)
        an = self.anatomy
        kw = dict(dtype=dtype, device=self.device)
        self._set_joints(an.betas, an.joints, an.tips)
        self.link_names = list(LINK_NAMES)
        self._rest_joints = torch.as_tensor(an.joints, **kw)
        self.wrist_rest = torch.tensor(MANO_TEMPLATE_WRIST_M, **kw)
        self.palm = PalmFrame(
            centre=(float(an.palm_centre[0]), float(an.palm_centre[1] - an.palm_size[1] / 2), float(an.palm_centre[2])),
            normal=(0.0, -1.0, 0.0),
            finger=(-1.0, 0.0, 0.0),
        )
        keypoints = [Keypoint(MANO_JOINT_NAMES[j], LINK_NAMES[j], (0.0, 0.0, 0.0)) for j in range(16)]
        for fi, f in enumerate(FINGERS):
            distal = FINGER_JOINTS[f][2]
            offset = an.tips[fi] - an.joints[distal]
            keypoints.append(Keypoint(f"{f}_tip", LINK_NAMES[distal], tuple(float(v) for v in offset), fingertip=True))
        self._build_geometry(
            anatomy_primitives(an),
            {link: i for i, link in enumerate(LINK_NAMES)},
            keypoints,
            num_surface_points=surface_points or 1024,
        )

    # ------------------------------------------------------------------ kinematics
    def link_transforms(self, pose: Tensor) -> Tensor:
        """(B, 9 + 45) → (B, 16, 4, 4): link i is MANO joint i's frame (link 0 the palm)."""
        t, r, q = self.split_pose(pose)
        rot = axis_angle_to_matrix(q.reshape(-1, 15, 3))
        return chain_transforms(rot, self._rest_joints, r, t)

    def forward(self, pose: Tensor):
        state = super().forward(pose)
        state.extras["joints"] = state.keypoints[:, :16]
        return state

    # ------------------------------------------------------------------ simulators
    def export_urdf(self, directory: str | Path) -> Path:
        """Write this hand (its betas) as a URDF into ``directory``; returns the file path.

        Each MANO joint becomes three revolute joints ``<joint>_rx``, ``_ry``, ``_rz``
        (intrinsic X-Y-Z Euler angles, with small dummy links between them): simulator
        targets must be converted with :meth:`urdf_joint_targets`, never copied from the
        45 axis-angle components. For that reason :meth:`urdf_path` stays None (cmt's
        contract expects a URDF whose joints are the hand's joints).
        """
        from .urdf_export import export_urdf

        return export_urdf(self, directory)

    def urdf_joint_targets(self, joints: Tensor) -> dict[str, Tensor]:
        """(B, 45) axis-angle joint values → ``{URDF joint name: (B,) angle}`` for :meth:`export_urdf`."""
        from .urdf_export import axis_angle_to_euler_targets

        return axis_angle_to_euler_targets(joints)

    def urdf_joint_values(self, joints: Tensor) -> dict[str, float]:
        """(45,) axis-angle joint values → every joint of :meth:`export_urdf`'s URDF by name."""
        return {name: float(v.reshape(-1)[0]) for name, v in self.urdf_joint_targets(joints.reshape(1, -1)).items()}

    def describe(self) -> dict:
        out = super().describe()
        out["betas"] = self.betas.cpu().tolist()
        out["hand_length_m"] = self.anatomy.hand_length
        return out
