"""The generic URDF hand: a description file + a URDF → a :class:`HandModel`.

Forward kinematics run on the full joint vector, by :class:`~cmt_core.hands.kinematics.LevelKinematics`
(default) or through pytorch-kinematics' chain; mimic joints
(from the URDF's ``<mimic>`` tags and the description's ``[mimic]`` table) are expanded
from the D actuated joints by one linear map, so gradients flow to the actuated joints.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import torch
from torch import Tensor

from ..errors import DescriptionError
from .articulated import ArticulatedHand
from .description import HandDescription, MimicRule, parse_urdf
from .kinematics import LevelKinematics
from .urdf_tools import build_chain

_MOVING = ("revolute", "continuous", "prismatic")


class URDFHand(ArticulatedHand):
    """A hand defined by a URDF and a description file.

    Collision primitives come from the URDF; a mapped link that collides by meshes gets a
    primitive fitted to them as the hand loads (:mod:`cmt_core.hands.fit`), recorded in
    :attr:`approximated` with its worst deviation.

    Parameters
    ----------
    description: path of the TOML description (see :mod:`cmt_core.hands.description`) or a
        parsed :class:`HandDescription`.
    device, dtype: where the tensors live (CPU by default).
    extra_mimic: further mimic rules, e.g. the optional J1/J2 coupling of a ShadowHand.
    name: override the description's name (variants of one hand).
    fk: ``"levels"`` (default: :class:`~cmt_core.hands.kinematics.LevelKinematics`, the
        tree evaluated level by level in plain torch, with the root pose folded in) or
        ``"pytorch-kinematics"`` (the chain pytorch-kinematics builds from the same URDF).
        Both agree to float precision (``tests/test_kinematics.py``); the levels are the
        faster of the two (``benchmarks/bench_hands.py``).
    """

    backend = "urdf"

    def __init__(
        self,
        description: str | Path | HandDescription,
        *,
        device: str | torch.device = "cpu",
        dtype: torch.dtype = torch.float32,
        extra_mimic: tuple[MimicRule, ...] = (),
        name: str | None = None,
        surface_points: int | None = None,
        fk: Literal["levels", "pytorch-kinematics"] = "levels",
    ):
        desc = description if isinstance(description, HandDescription) else HandDescription.from_file(description)
        self.description = desc
        self.name = name or desc.name
        self.device = torch.device(device)
        if self.device.type == "cuda" and not torch.cuda.is_available():
            raise RuntimeError("device='cuda' requested but no CUDA device is available; use device='cpu'")
        self.dtype = dtype
        facts = parse_urdf(desc.urdf)
        self._facts = facts
        self._urdf_path = str(desc.urdf)
        self.chain = build_chain(desc.urdf.read_bytes(), str(desc.urdf)).to(dtype=dtype, device=self.device)
        full_names = list(self.chain.get_joint_parameter_names())
        rules = {r.joint: r for r in (*facts.mimic, *desc.mimic, *extra_mimic)}
        for j, r in rules.items():
            if j not in full_names or r.source not in full_names:
                raise DescriptionError(f"{desc.path}: mimic rule {j} <- {r.source} names a joint the URDF does not move")
        # resolve chains of mimic rules to an actuated source
        def resolve(j, depth=0):
            if j not in rules:
                return j, 1.0, 0.0
            if depth > len(rules):
                raise DescriptionError(f"{desc.path}: mimic rules form a cycle at {j}")
            src, m, o = resolve(rules[j].source, depth + 1)
            return src, rules[j].multiplier * m, rules[j].multiplier * o + rules[j].offset

        self.joint_names = [n for n in full_names if n not in rules]
        D, F = len(self.joint_names), len(full_names)
        expand = torch.zeros(D, F, dtype=dtype)
        offset = torch.zeros(F, dtype=dtype)
        for f, n in enumerate(full_names):
            src, m, o = resolve(n)
            expand[self.joint_names.index(src), f] = m
            offset[f] = o
        self._expand = expand.to(self.device)
        self._offset = offset.to(self.device)
        self.full_joint_names = full_names

        limits = {j.name: (j.lower, j.upper) for j in facts.joints}
        # a mimic joint coupled with an offset (value = multiplier * source + offset) starts part-way
        # through its range and can run past its limit: its source's range narrows so that it
        # stays within its own limits, as a simulator holds it
        types = {j.name: j.type for j in facts.joints}
        for n in full_names:
            src, m, o = resolve(n)
            if src == n or abs(o) < 1e-12 or abs(m) < 1e-12 or types.get(n) == "continuous":
                continue
            a, b = sorted(((limits[n][0] - o) / m, (limits[n][1] - o) / m))
            lo, hi = max(limits[src][0], a), min(limits[src][1], b)
            if lo <= hi:
                limits[src] = (lo, hi)
        self.joint_limits = torch.tensor(
            [[limits[n][0] for n in self.joint_names], [limits[n][1] for n in self.joint_names]], dtype=dtype, device=self.device
        )
        if (self.joint_limits[0] > self.joint_limits[1]).any():
            raise DescriptionError(f"{desc.urdf}: a joint has lower limit above upper limit")
        open_vals = torch.zeros(D, dtype=dtype)
        for n, v in desc.open_pose.items():
            if n not in self.joint_names:
                if n in rules:
                    continue  # a mimic joint follows its source (e.g. a coupled variant)
                raise DescriptionError(f"{desc.path}: [open_pose] sets {n!r}, which is not a joint of {desc.urdf.name}")
            open_vals[self.joint_names.index(n)] = v
        self.open_joints = self.clamp_joints(open_vals.to(self.device))
        self.palm = desc.palm

        self.link_names = list(facts.links)
        self._root_link = self.link_names.index(facts.root_link)  # its transform is the root pose
        self._frame_indices = self.chain.get_frame_indices(*self.link_names)
        if fk not in ("levels", "pytorch-kinematics"):
            raise ValueError(f"fk must be 'levels' or 'pytorch-kinematics', got {fk!r}")
        self.fk = fk
        self._levels = LevelKinematics(facts, full_names, self.link_names, dtype=dtype, device=self.device)
        from .fit import fit_link_meshes

        fits = fit_link_meshes(facts, links=desc.link_parts)  # mapped links with mesh collision
        self.approximated = {
            link: {"kind": f.kind, "pieces": len(f.primitives), "worst_mm": round(f.worst_mm, 2), "mean_mm": round(f.mean_mm, 2), "where": "load"}
            for link, f in fits.items()
        }
        for link, rec in desc.fitted.items():
            self.approximated.setdefault(link, {**rec, "where": "urdf"})
        self.unmodelled_meshes = tuple(l for l in facts.mesh_links() if l not in fits)
        self._build_geometry(
            (*facts.primitives, *(p for f in fits.values() for p in f.primitives)),
            desc.link_parts,
            desc.keypoints,
            num_surface_points=surface_points or desc.surface_points,
        )

    @property
    def link_bodies(self) -> list[int]:
        """(L,) rigid body of each link: a link fixed to its parent shares the parent's body."""
        parent = {j.child: j.parent for j in self._facts.joints if j.type == "fixed"}

        def body(link):
            while link in parent:
                link = parent[link]
            return self.link_names.index(link)

        return [body(l) for l in self.link_names]

    def urdf_path(self) -> str | None:
        return self._urdf_path

    def expand_joints(self, joints: Tensor) -> Tensor:
        """(B, D) actuated → (B, F) every moving joint of the URDF (pytorch-kinematics order)."""
        return joints @ self._expand + self._offset

    def full_joint_dict(self, joints: Tensor) -> dict[str, float]:
        """(D,) actuated values → every URDF joint by name, mimic joints included."""
        full = self.expand_joints(joints.reshape(1, -1))[0]
        return dict(zip(self.full_joint_names, full.tolist()))

    def urdf_joint_values(self, joints: Tensor) -> dict[str, float]:
        """(D,) actuated values → every URDF joint by name (:meth:`full_joint_dict`)."""
        return self.full_joint_dict(joints)

    def link_transforms(self, pose: Tensor) -> Tensor:
        root = self.root_transform(pose)
        full = self.expand_joints(pose[:, 9:])
        if self.fk == "levels":
            return self._levels(full, root)
        frames = self.chain.forward_kinematics(full, frame_indices=self._frame_indices)
        local = torch.stack([frames[n].get_matrix() for n in self.link_names], dim=1)  # (B, L, 4, 4)
        return root[:, None] @ local

    def _moved_to(self, device):
        self.chain = self.chain.to(device=device)
        self._levels = self._levels.to(device)
        self._frame_indices = self._frame_indices.to(device)
