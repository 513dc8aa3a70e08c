"""Batched forward kinematics of a URDF tree, evaluated level by level.

An independent, plain-torch evaluation of the tree that pytorch-kinematics also evaluates:
it walks the tree breadth-first so that all links at one depth are computed in one batched
matrix product (a ShadowHand has 7 levels). It checks pytorch-kinematics (and the
reference URDFs) in ``tests/test_kinematics.py`` and is an alternative backend of
:class:`~cmt_core.hands.urdf_hand.URDFHand` (``fk="levels"``).
"""

from __future__ import annotations

import torch
from torch import Tensor

from .description import UrdfFacts


class LevelKinematics:
    """Link transforms (B, L, 4, 4) relative to the root, from full joint values (B, F).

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
        order = sorted(facts.links, key=lambda l: depth[l])  # root first
        self._slot = {l: i for i, l in enumerate(order)}  # position in the working buffer
        self.levels = []
        col = {n: i for i, n in enumerate(joint_order)}
        for lev in range(1, max(depth.values()) + 1):
            links = [l for l in order if depth[l] == lev]
            joints = [by_child[l] for l in links]
            origin = torch.tensor([j.origin for j in joints], dtype=dtype, device=device)  # (n, 4, 4)
            axis = torch.tensor([j.axis for j in joints], dtype=dtype, device=device)
            kind = torch.tensor(
                [1 if j.type in ("revolute", "continuous") else 2 if j.type == "prismatic" else 0 for j in joints],
                device=device,
            )
            cols = torch.tensor([col.get(j.name, -1) for j in joints], device=device)
            # buffer order is `order` (root first, then level by level), so a parent always
            # sits in the part of the buffer computed before this level
            parents = torch.tensor([self._slot[j.parent] for j in joints], device=device)
            self.levels.append((parents, origin, axis, kind, cols))
        self._out = torch.tensor([self._slot[l] for l in self.link_names], device=device)
        self._num = len(order)

    def to(self, device) -> "LevelKinematics":
        self.levels = [tuple(t.to(device) for t in lev) for lev in self.levels]
        self._out = self._out.to(device)
        return self

    def __call__(self, q: Tensor) -> Tensor:
        b = q.shape[0]
        buffer = torch.eye(4, dtype=q.dtype, device=q.device).expand(b, 1, 4, 4)
        qpad = torch.cat([q, torch.zeros(b, 1, dtype=q.dtype, device=q.device)], dim=-1)
        for parents, origin, axis, kind, cols in self.levels:
            theta = qpad[:, cols]  # (B, n); fixed joints read the zero pad column
            motion = _joint_motion(axis, kind, theta)  # (B, n, 4, 4)
            T = buffer[:, parents] @ (origin @ motion)
            buffer = torch.cat([buffer, T], dim=1)
        return buffer[:, self._out]


def _joint_motion(axis: Tensor, kind: Tensor, theta: Tensor) -> Tensor:
    """(n, 3) unit axes, (n,) kinds (0 fixed, 1 revolute, 2 prismatic), (B, n) values → (B, n, 4, 4)."""
    b, n = theta.shape
    rev = (kind == 1).to(theta.dtype)
    pri = (kind == 2).to(theta.dtype)
    angle = theta * rev
    s, c = torch.sin(angle), torch.cos(angle)
    x, y, z = axis[:, 0], axis[:, 1], axis[:, 2]
    C = 1 - c
    R = torch.stack(
        [
            c + x * x * C, x * y * C - z * s, x * z * C + y * s,
            y * x * C + z * s, c + y * y * C, y * z * C - x * s,
            z * x * C - y * s, z * y * C + x * s, c + z * z * C,
        ],
        dim=-1,
    ).reshape(b, n, 3, 3)
    t = (theta * pri)[..., None] * axis
    top = torch.cat([R, t[..., None]], dim=-1)
    bottom = torch.tensor([0, 0, 0, 1], dtype=theta.dtype, device=theta.device).expand(b, n, 1, 4)
    return torch.cat([top, bottom], dim=-2)
