"""The hand interface every part of cmt talks to (docs/adding_a_hand.md).

Shape letters, used the same way everywhere in cmt:

====  =====================================================
B     batch of poses
N     object points
P     hand surface sample points
D     actuated joints of the hand
K     keypoints (for the distance term of grasp recovery)
J     canonical parts (16, see :mod:`cmt_core.parts`)
L     rigid links of an articulated hand
M     collision primitives
F     fingertips
====  =====================================================

A **pose** is one flat tensor ``q`` of shape ``(B, 9 + D)``:
``q[:, 0:3]`` root translation in metres, ``q[:, 3:9]`` root rotation in the continuous 6D
representation (:func:`cmt_core.rotations.rot6d_to_matrix`), ``q[:, 9:]`` joint values in
the order of :attr:`HandModel.joint_names` (radians for revolute joints, metres for
prismatic ones). Files address joints by name (:meth:`HandModel.joints_to_dict`).
"""

from __future__ import annotations

import abc
import os
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Literal, Mapping, Sequence

import torch
from torch import Tensor

from ..errors import JointLimitError
from ..parts import NUM_PARTS
from ..rotations import matrix_to_rot6d, rot6d_to_matrix

ROOT_DIMS = 9  #: translation (3) + 6D rotation (6) at the front of every pose


@dataclass(frozen=True)
class PalmFrame:
    """Palm geometry in the root frame at the open pose (used to initialise grasps).

    ``centre``: (3,) a point on the palm's inner surface, metres.
    ``normal``: (3,) unit vector out of the palm, towards where an object is held.
    ``finger``: (3,) unit vector from the wrist towards the fingertips, orthogonal to
    ``normal``.
    """

    centre: tuple[float, float, float]
    normal: tuple[float, float, float]
    finger: tuple[float, float, float]


class _OnFirstRead:
    """A dataclass field that also takes a zero-argument function, called on first read.

    Lets a hand hand out a value that is costly and often unused (surface normals, which
    grasp recovery never reads) without computing it in every forward pass. Reading the
    field always gives the value; ``dataclasses.replace`` and ``asdict`` read it too.
    """

    def __set_name__(self, owner, name: str) -> None:
        self._slot = "_" + name

    def __get__(self, obj, owner=None):
        if obj is None:
            raise AttributeError(self._slot)  # tells dataclasses the field has no default
        value = obj.__dict__[self._slot]
        if callable(value) and not isinstance(value, Tensor):
            value = obj.__dict__[self._slot] = value()
        return value

    def __set__(self, obj, value) -> None:
        obj.__dict__[self._slot] = value


@dataclass
class HandState:
    """Everything :meth:`HandModel.forward` computes for a batch of poses (world frame).

    The ``part_centres`` of parts the hand lacks are zeros; use
    :attr:`HandModel.part_mask` to mask them. ``surface_normals`` may be given as a
    zero-argument function returning the tensor; it is then computed on first read.
    """

    pose: Tensor  #: (B, 9 + D) the pose this state was computed from
    root_transform: Tensor  #: (B, 4, 4) root link in the world
    surface_points: Tensor  #: (B, P, 3) metres
    surface_normals: Tensor = _OnFirstRead()  #: (B, P, 3) unit, outward
    keypoints: Tensor  #: (B, K, 3) metres
    fingertips: Tensor  #: (B, F, 3) metres
    part_centres: Tensor  #: (B, J=16, 3) centroid of each part's surface points
    link_transforms: Tensor | None = None  #: (B, L, 4, 4) for articulated hands
    extras: dict = field(default_factory=dict)

    @property
    def batch_size(self) -> int:
        return self.pose.shape[0]


class HandModel(abc.ABC):
    """A hand cmt can map, recover and simulate (abstract base of every hand model).

    Subclasses fill the static attributes in ``__init__`` and implement :meth:`forward`
    and :meth:`signed_distance`. All tensors live on :attr:`device` with :attr:`dtype`.
    """

    #: registry name, e.g. ``"shadowhand"``
    name: str
    #: short word for how the model is computed, e.g. ``"urdf"``, ``"mano-builtin"``
    backend: str
    #: links whose collision geometry cmt approximates by primitives fitted to meshes:
    #: ``{link: {"kind", "worst_mm", "mean_mm", "where"}}`` (empty: nothing approximated)
    approximated: Mapping[str, dict] = MappingProxyType({})
    #: links that collide in the URDF by meshes cmt's model does not have (carrying no part)
    unmodelled_meshes: tuple[str, ...] = ()
    #: D actuated joint names, in pose order
    joint_names: list[str]
    #: (2, D) rows [lower, upper]
    joint_limits: Tensor
    #: (D,) the open (pre-grasp) joint values
    open_joints: Tensor
    #: (P,) int64 canonical part id of every surface sample point
    surface_parts: Tensor
    #: K keypoint names
    keypoint_names: list[str]
    #: (K,) canonical part of each keypoint, −1 for a keypoint on no part
    keypoint_parts: Tensor
    #: F fingertip names (a fingertip is a keypoint on a distal part)
    fingertip_names: list[str]
    #: (F,) canonical part id of each fingertip
    fingertip_parts: Tensor
    #: palm frame at the open pose, in the root frame
    palm: PalmFrame
    device: torch.device
    dtype: torch.dtype

    # ------------------------------------------------------------------ computed
    @abc.abstractmethod
    def forward(self, pose: Tensor) -> HandState:
        """Batched, differentiable kinematics. pose: (B, 9 + D) → :class:`HandState`."""

    @abc.abstractmethod
    def signed_distance(self, state: HandState, points: Tensor) -> Tensor:
        """Signed distance (metres) from points to the hand's collision geometry.

        points: (B, N, 3) or (N, 3) world-frame points. Returns (B, N): negative inside the
        hand, positive outside. Differentiable in both the pose and the points.
        """

    def keypoint_link(self, keypoint: str) -> str | None:
        """Name of the link that carries a keypoint (None for hands without links)."""
        return None

    def keypoint_distances(self, state: HandState) -> Tensor:
        """(B, K) signed distance (metres) from each keypoint to the geometry of its own link.

        A hand made of links measures each keypoint against the collision geometry of the
        link that carries it (``inf`` where that link has none); this default measures it
        against the whole hand.
        """
        return self.signed_distance(state, state.keypoints)

    def part_centres(self, pose: Tensor) -> Tensor:
        """(B, 9 + D) poses → (B, J=16, 3) part centres, as ``forward(pose).part_centres``.

        Fits of part centres call this many times; a hand that can compute them without its
        surface points overrides it (:class:`~cmt_core.hands.articulated.ArticulatedHand` does).
        """
        return self.forward(pose).part_centres

    def urdf_path(self) -> str | None:
        """Path of a URDF describing this hand for simulators, or None if it has none."""
        return None

    def export_urdf(self, directory: str | os.PathLike) -> Path | None:
        """Write a URDF of this hand into ``directory`` and return the file's path, for a hand
        without a URDF of its own (:meth:`urdf_path` is None) that a physics simulator can
        still load; None when the hand cannot be written as a URDF (the default).

        The exported URDF may have other joints than :attr:`joint_names` (MANO writes three
        Euler joints per axis-angle joint); :meth:`urdf_joint_values` gives their values.
        """
        return None

    def urdf_joint_values(self, joints: Tensor) -> dict[str, float]:
        """(D,) joint values → the value of every moving joint of the simulated URDF, by name.

        The default is the hand's own joints (:meth:`joints_to_dict`); a URDF hand adds its
        mimic joints, a hand with an exported URDF converts to that URDF's joints.
        """
        return self.joints_to_dict(joints)

    # ------------------------------------------------------------------ collision primitives
    #: (M,) int64 index in ``link_names`` of the link carrying each collision primitive, for a
    #: hand whose collision geometry is primitives on rigid links; None otherwise
    primitive_links: Tensor | None = None
    #: (P,) int64 index in ``link_names`` of the link carrying each surface sample point, for a
    #: hand made of rigid links; None otherwise
    surface_links: Tensor | None = None

    @property
    def has_link_primitives(self) -> bool:
        """Whether the hand's collision geometry is primitives on links whose surface points are
        known per link: the capability the self-penetration term needs (every
        :class:`~cmt_core.hands.articulated.ArticulatedHand` has it)."""
        return self.primitive_links is not None and self.surface_links is not None

    def primitive_distances(self, points: Tensor, link_transforms: Tensor) -> Tensor:
        """(B, N, 3) world points, (B, L, 4, 4) link transforms → (B, M, N) signed distance
        (metres) of every point to every collision primitive; for hands with
        :attr:`has_link_primitives`."""
        raise NotImplementedError(f"{self.name}: its collision geometry is not primitives on links")

    def primitive_pair_distances(self, points: Tensor, primitives: Tensor, link_transforms: Tensor) -> Tensor:
        """(B, K, 3) world points, (B, K) primitive indices, (B, L, 4, 4) link transforms →
        (B, K) signed distance of each point to its own primitive; for hands with
        :attr:`has_link_primitives`."""
        raise NotImplementedError(f"{self.name}: its collision geometry is not primitives on links")

    # ------------------------------------------------------------------ derived
    @property
    def num_joints(self) -> int:
        return len(self.joint_names)

    @property
    def pose_dim(self) -> int:
        return ROOT_DIMS + self.num_joints

    @property
    def num_surface_points(self) -> int:
        return int(self.surface_parts.shape[0])

    @property
    def part_mask(self) -> Tensor:
        """(J,) bool: which canonical parts this hand has surface points on."""
        counts = torch.bincount(self.surface_parts.cpu(), minlength=NUM_PARTS)
        return (counts > 0).to(self.device)

    @property
    def parts_present(self) -> list[int]:
        return [int(i) for i in torch.nonzero(self.part_mask.cpu()).flatten()]

    def palm_vectors(self) -> tuple[Tensor, Tensor, Tensor]:
        """:attr:`palm` as (3,) tensors on the hand's device and dtype: centre (m), normal, finger."""
        kw = dict(dtype=self.dtype, device=self.device)
        return (torch.tensor(self.palm.centre, **kw), torch.tensor(self.palm.normal, **kw),
                torch.tensor(self.palm.finger, **kw))

    def to(self, device: str | torch.device) -> "HandModel":
        """Move every tensor attribute to ``device`` (in place) and return self."""
        device = torch.device(device)
        if device.type == "cuda" and not torch.cuda.is_available():
            raise RuntimeError(
                "a CUDA device was requested but torch.cuda.is_available() is False; "
                "use device='cpu' or install a CUDA build of torch"
            )
        for key, value in list(vars(self).items()):
            if isinstance(value, Tensor):
                setattr(self, key, value.to(device))
        self.device = device
        self._moved_to(device)
        return self

    def _moved_to(self, device: torch.device) -> None:
        """Hook for subclasses holding tensors in nested objects."""

    # ------------------------------------------------------------------ poses
    def make_pose(
        self,
        translation: Tensor | None = None,
        rotation: Tensor | None = None,
        joints: Tensor | None = None,
        batch_size: int | None = None,
    ) -> Tensor:
        """Pack (B, 3) translation, (B, 3, 3) rotation and (B, D) joints into (B, 9 + D).

        Missing pieces default to zero translation, identity rotation and the open pose.
        """
        b = batch_size
        for x in (translation, rotation, joints):
            if x is not None:
                b = x.shape[0]
        b = b or 1
        kw = dict(device=self.device, dtype=self.dtype)
        if translation is None:
            translation = torch.zeros(b, 3, **kw)
        if rotation is None:
            rotation = torch.eye(3, **kw).expand(b, 3, 3)
        if joints is None:
            joints = self.open_joints.expand(b, -1)
        return torch.cat(
            [translation.to(**kw), matrix_to_rot6d(rotation.to(**kw)), joints.to(**kw)], dim=-1
        )

    @staticmethod
    def split_pose(pose: Tensor, rotation: Literal["matrix", "6d"] = "matrix") -> tuple[Tensor, Tensor, Tensor]:
        """(B, 9 + D) → translation (B, 3), rotation, joints (B, D).

        rotation: "matrix" gives the rotation matrix (B, 3, 3); "6d" the pose's own 6D
        parameters (B, 6), as an optimiser moves them (``torch.cat`` of the three is the pose).
        """
        t, r6, q = pose[:, 0:3], pose[:, 3:ROOT_DIMS], pose[:, ROOT_DIMS:]
        if rotation == "6d":
            return t, r6, q
        if rotation != "matrix":
            raise ValueError(f"rotation must be 'matrix' or '6d', got {rotation!r}")
        return t, rot6d_to_matrix(r6), q

    def root_transform(self, pose: Tensor) -> Tensor:
        """(B, 9 + D) → (B, 4, 4) homogeneous transform of the root link."""
        t, r, _ = self.split_pose(pose)
        out = torch.zeros(pose.shape[0], 4, 4, dtype=pose.dtype, device=pose.device)
        out[:, :3, :3] = r
        out[:, :3, 3] = t
        out[:, 3, 3] = 1
        return out

    def clamp_joints(self, joints: Tensor) -> Tensor:
        """Clamp (B, D) joint values into the limits."""
        return torch.maximum(torch.minimum(joints, self.joint_limits[1]), self.joint_limits[0])

    def joints_to_dict(self, joints: Tensor | Sequence[float]) -> dict[str, float]:
        """(D,) joint values → ``{joint name: value}``."""
        values = [float(v) for v in (joints.tolist() if isinstance(joints, Tensor) else joints)]
        if len(values) != self.num_joints:
            raise ValueError(f"{self.name}: expected {self.num_joints} joint values, got {len(values)}")
        return dict(zip(self.joint_names, values))

    def joints_from_dict(
        self, values: Mapping[str, float], *, check_limits: bool = True, tolerance: float = 1e-4
    ) -> Tensor:
        """``{joint name: value}`` → (D,) tensor; unknown or missing names raise.

        With ``check_limits`` a value outside the limits (beyond ``tolerance``) raises
        :class:`JointLimitError` naming the joint and its range.
        """
        unknown = sorted(set(values) - set(self.joint_names))
        missing = [n for n in self.joint_names if n not in values]
        if unknown:
            raise JointLimitError(
                f"{self.name}: unknown joint names {unknown}; this hand's joints are {self.joint_names}"
            )
        if missing:
            raise JointLimitError(f"{self.name}: missing joint values for {missing}")
        out = torch.tensor([float(values[n]) for n in self.joint_names], dtype=self.dtype, device=self.device)
        if not torch.isfinite(out).all():
            bad = [n for n, v in zip(self.joint_names, out.tolist()) if v != v or abs(v) == float("inf")]
            raise JointLimitError(f"{self.name}: non-finite joint values for {bad}")
        if check_limits:
            lo, hi = self.joint_limits
            bad = [
                f"{n}={v:.4f} not in [{a:.4f}, {b:.4f}]"
                for n, v, a, b in zip(self.joint_names, out.tolist(), lo.tolist(), hi.tolist())
                if v < a - tolerance or v > b + tolerance
            ]
            if bad:
                raise JointLimitError(
                    f"{self.name}: joints out of limits: {'; '.join(bad)}. "
                    "Clamp them (HandModel.clamp_joints) or fix the grasp file."
                )
        return out

    def describe(self) -> dict:
        """JSON-ready summary used by ``cmt hands``."""
        from ..parts import PART_NAMES

        return {
            "name": self.name,
            "backend": self.backend,
            "num_joints": self.num_joints,
            "joint_names": list(self.joint_names),
            "joint_limits": self.joint_limits.cpu().tolist(),
            "parts_present": [PART_NAMES[i] for i in self.parts_present],
            "num_surface_points": self.num_surface_points,
            "num_keypoints": len(self.keypoint_names),
            "fingertips": list(self.fingertip_names),
            "approximated": dict(self.approximated),
            "unmodelled_meshes": list(self.unmodelled_meshes),
        }
