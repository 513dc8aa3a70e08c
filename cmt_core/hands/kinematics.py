"""Batched forward kinematics of a URDF tree, evaluated level by level.

A plain-torch evaluation of the tree that pytorch-kinematics also evaluates, and the
default backend of :class:`~cmt_core.hands.urdf_hand.URDFHand` (``fk="levels"``; the other
is ``fk="pytorch-kinematics"``). ``tests/test_kinematics.py`` checks it against
pytorch-kinematics on every URDF hand and on the reference URDFs.

Two things make it cheap on CPUs, where a step of grasp recovery is dominated by the number
of small tensor operations rather than by arithmetic:

- **Every joint's local transform in one expression.** A joint's transform is its fixed
  origin O times its motion. With Rodrigues' formula R(θ) = I + sin θ·K + (1 − cos θ)·K²
  (K the skew matrix of the unit axis) and a prismatic shift θ·a,

      O·M(θ) = O + sin θ·A₁ + (1 − cos θ)·A₂ + θ·A₃,

  with A₁ = [R_O K | 0], A₂ = [R_O K² | 0] for revolute joints and A₃ = [0 | R_O a] for
  prismatic ones (zero elsewhere; fixed joints read θ = 0). A₁…A₃ are precomputed, so all
  local transforms are one weighted sum.
- **One product per tree level.** Links are grouped by depth; a level's parents all sit in
  the level above, so each level is one batched product with the (gathered) level above.
  A ShadowHand has 8 levels.
"""

from __future__ import annotations

import torch
from torch import Tensor

from .description import UrdfFacts


class LevelKinematics:
    """Link transforms (B, L, 4, 4) from full joint values (B, F).

    ``joint_order``: the F moving joint names in the order of the joint vector.
    ``link_names``: the L links to return, in order.
    """

    def __init__(self, facts: UrdfFacts, joint_order: list[str], link_names: list[str], dtype=torch.float32, device="cpu"):
        by_child = {j.child: j for j in facts.joints}
        depth = {facts.root_link: 0}

        def d(link):
            if link not in depth:
                depth[link] = d(by_child[link].parent) + 1
            return depth[link]

        for link in facts.links:
            d(link)
        self.link_names = list(link_names)
        order = sorted(facts.links, key=lambda l: depth[l])  # root first, then level by level
        joints = [by_child[l] for l in order[1:]]  # the joint above each non-root link
        col = {n: i for i, n in enumerate(joint_order)}
        f64 = torch.float64
        origin = torch.tensor([j.origin for j in joints], dtype=f64).reshape(-1, 4, 4)  # (n, 4, 4)
        axis = torch.tensor([j.axis for j in joints], dtype=f64).reshape(-1, 3)
        axis = axis / axis.norm(dim=-1, keepdim=True).clamp_min(1e-12)
        skew = torch.zeros(len(joints), 3, 3, dtype=f64)
        skew[:, 0, 1], skew[:, 0, 2], skew[:, 1, 2] = -axis[:, 2], axis[:, 1], -axis[:, 0]
        skew = skew - skew.transpose(1, 2)
        revolute = torch.tensor([j.type in ("revolute", "continuous") for j in joints], dtype=torch.bool)[:, None, None]
        prismatic = torch.tensor([j.type == "prismatic" for j in joints], dtype=torch.bool)[:, None]
        rot = origin[:, :3, :3]
        terms = torch.zeros(len(joints), 3, 4, 4, dtype=f64)  # (n, 3, 4, 4): A₁, A₂, A₃
        terms[:, 0, :3, :3] = torch.where(revolute, rot @ skew, 0.0)
        terms[:, 1, :3, :3] = torch.where(revolute, rot @ skew @ skew, 0.0)
        terms[:, 2, :3, 3] = torch.where(prismatic, (rot @ axis[..., None])[..., 0], 0.0)
        self._origin = origin.to(dtype=dtype, device=device)
        self._terms = terms.to(dtype=dtype, device=device)
        # joint-vector column of each link's joint; fixed joints read the zero pad column F
        self._cols = torch.tensor([col.get(j.name, len(joint_order)) for j in joints], dtype=torch.long, device=device)
        # `joints` is in level order, so level l is the next `_level_sizes[l]` rows; each
        # level's parents index the level above (None: the level above, in order)
        self._level_sizes: list[int] = []
        self._parents: list[Tensor | None] = []
        for lev in range(1, max(depth.values()) + 1):
            children = [j for j in joints if depth[j.child] == lev]
            above = [l for l in order if depth[l] == lev - 1]
            parents = [above.index(j.parent) for j in children]
            self._level_sizes.append(len(children))
            self._parents.append(None if parents == list(range(len(above))) else torch.tensor(parents, dtype=torch.long, device=device))
        slot = {l: i for i, l in enumerate(order)}
        self._out = torch.tensor([slot[l] for l in self.link_names], dtype=torch.long, device=device)

    def to(self, device) -> "LevelKinematics":
        self._origin, self._terms, self._cols, self._out = (
            t.to(device) for t in (self._origin, self._terms, self._cols, self._out)
        )
        self._parents = [None if g is None else g.to(device) for g in self._parents]
        return self

    def local_transforms(self, q: Tensor) -> Tensor:
        """(B, F) joint values → (B, n, 4, 4) each non-root link relative to its parent."""
        theta = torch.cat([q, q.new_zeros(q.shape[0], 1)], dim=-1)[:, self._cols]  # (B, n)
        coef = torch.stack([torch.sin(theta), 1 - torch.cos(theta), theta], dim=-1)  # (B, n, 3)
        return self._origin + torch.einsum("bnk,nkij->bnij", coef, self._terms)

    def __call__(self, q: Tensor, root: Tensor | None = None) -> Tensor:
        """(B, F) joint values [, (B, 4, 4) root pose] → (B, L, 4, 4) link transforms.

        Without ``root`` the transforms are relative to the root link.
        """
        local = self.local_transforms(q).split(self._level_sizes, dim=1)  # one split: one backward node
        above = (torch.eye(4, dtype=q.dtype, device=q.device).expand(q.shape[0], 1, 4, 4) if root is None else root[:, None])
        levels = [above]
        for gather, level in zip(self._parents, local):
            parents = above if gather is None else above.index_select(1, gather)
            above = parents @ level
            levels.append(above)
        return torch.cat(levels, dim=1).index_select(1, self._out)
