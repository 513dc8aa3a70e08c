"""Hand-side penetration terms: object points inside the hand, and the hand inside itself.

Both are sums of ReLU(−d) over many (point, primitive) pairs of which only a few are ever
close. Each term keeps an **active set**: :meth:`refresh` evaluates every pair without
gradients and keeps, per grasp, the ``active`` pairs of least distance; the differentiable
evaluation between refreshes touches only those. The optimiser refreshes every few steps;
:meth:`max_depth` (used by the filters) always evaluates every pair.

Self-penetration is a capability, not a class check: a hand offers it when its collision
geometry is primitives on links (:attr:`HandModel.has_link_primitives
<cmt_core.hands.model.HandModel.has_link_primitives>`: ``primitive_links``,
``surface_links``, ``primitive_distances``, ``primitive_pair_distances``), as every
:class:`~cmt_core.hands.articulated.ArticulatedHand` does. :func:`self_collision_for` returns
None for any other hand and the energy skips the term. Adjacency (which link pairs may touch)
is measured like MoveIt's "adjacent / always in collision" matrix: at the open pose, links
whose geometry lies within ``adjacency_gap`` of each other (a phalanx and its parent, a thumb
base in the palm) are adjacent and never penalised; every other pair is.

E_spen = Σ ReLU(−d_m(q)) over sampled surface points q and primitives m of links not
adjacent to q's link; E_pen's object part = Σ ReLU(−φ(o)) over object samples o. Metres.
"""

from __future__ import annotations

import torch
from torch import Tensor

from ..hands.model import HandModel, HandState
from ..hands.primitives import farthest_point_indices

class ObjectInHand:
    """Σ ReLU(−φ(o)) over object samples o (N, 3) inside the hand, per grasp (B,).

    With ``candidates`` > 0, :meth:`refresh` also keeps the ``candidates`` pairs of least
    distance (a wider set than the active one), and :meth:`refresh_active` re-chooses the
    active pairs among them, without gradients, at the cost of evaluating those pairs only:
    a hand that closes between two full refreshes then meets no object point the term does
    not watch (a thin wall passes between hand samples, so the object's own distance does
    not see it either)."""

    def __init__(self, hand: HandModel, object_points: Tensor, active: int = 96, candidates: int = 0):
        self.hand = hand
        self.points = object_points
        total = object_points.shape[0] * (len(hand.primitive_links) if hand.has_link_primitives else 1)
        self.active = int(min(active, total))
        self.candidates = int(min(candidates, total)) if candidates > self.active else 0
        self._pairs: tuple[Tensor, Tensor] | None = None
        self._candidates: tuple[Tensor, Tensor] | None = None

    def refresh(self, state: HandState) -> None:
        with torch.no_grad():
            b = state.batch_size
            if self.hand.has_link_primitives and state.link_transforms is not None:
                pts = self.points[None].expand(b, -1, -1)
                d = self.hand.primitive_distances(pts, state.link_transforms)  # (B, M, N)
                n = d.shape[-1]
                idx = d.flatten(1).topk(max(self.active, self.candidates), largest=False).indices  # ascending
                self._candidates = (idx % n, idx // n) if self.candidates else None
                idx = idx[:, : self.active]
                self._pairs = (idx % n, idx // n)
            else:
                d = self.hand.signed_distance(state, self.points)  # (B, N)
                idx = d.topk(min(self.active, d.shape[-1]), largest=False).indices
                self._pairs = (idx, None)
                self._candidates = None

    def refresh_active(self, state: HandState) -> None:
        """Re-choose the active pairs among the last full refresh's candidates (a full
        refresh when this batch has none yet; nothing for a hand whose collision geometry
        is not primitives on links, which keeps no candidates)."""
        if self._pairs is None or self._pairs[0].shape[0] != state.batch_size:
            self.refresh(state)
            return
        if self._candidates is None:
            return
        with torch.no_grad():
            point_idx, prims = self._candidates
            d = self.hand.primitive_pair_distances(self.points[point_idx], prims, state.link_transforms)  # (B, C)
            keep = d.topk(self.active, largest=False).indices
            self._pairs = (point_idx.gather(1, keep), prims.gather(1, keep))

    def __call__(self, state: HandState) -> Tensor:
        if self._pairs is None or self._pairs[0].shape[0] != state.batch_size:
            self.refresh(state)
        point_idx, prims = self._pairs
        pts = self.points[point_idx]  # (B, K, 3)
        if prims is None:
            d = self.hand.signed_distance(state, pts)
        else:
            d = self.hand.primitive_pair_distances(pts, prims, state.link_transforms)
        return torch.relu(-d).sum(-1)

    def max_depth(self, state: HandState) -> Tensor:
        """(B,) deepest object sample inside the hand, metres (every sample)."""
        with torch.no_grad():
            return torch.relu(-self.hand.signed_distance(state, self.points)).max(-1).values


class SelfCollision:
    """E_spen for states of one hand (built by :func:`self_collision_for`)."""

    def __init__(self, hand: HandModel, points: Tensor, mask: Tensor, active: int = 64):
        self.hand = hand
        self.points = points  #: (Q,) surface point indices
        self.mask = mask  #: (M, Q) bool: primitive m may not contain point q
        self.active = int(min(active, int(mask.numel())))
        self._pairs: tuple[Tensor, Tensor] | None = None

    def _all(self, state: HandState) -> Tensor:
        pts = state.surface_points[:, self.points]
        d = self.hand.primitive_distances(pts, state.link_transforms)  # (B, M, Q)
        return torch.where(self.mask[None], d, torch.full_like(d, float("inf")))

    def refresh(self, state: HandState) -> None:
        with torch.no_grad():
            d = self._all(state)
            q = d.shape[-1]
            idx = d.flatten(1).topk(self.active, largest=False).indices
            self._pairs = (self.points[idx % q], idx // q)

    def __call__(self, state: HandState) -> Tensor:
        """(B,) E_spen over the active pairs."""
        if self._pairs is None or self._pairs[0].shape[0] != state.batch_size:
            self.refresh(state)
        point_idx, prims = self._pairs
        pts = torch.gather(state.surface_points, 1, point_idx[..., None].expand(-1, -1, 3))
        d = self.hand.primitive_pair_distances(pts, prims, state.link_transforms)
        return torch.relu(-d).sum(-1)

    def max_depth(self, state: HandState) -> Tensor:
        """(B,) deepest self-penetration, metres (every pair)."""
        with torch.no_grad():
            return torch.relu(-self._all(state)).flatten(1).max(-1).values


def self_collision_for(hand: HandModel, num_points: int = 192, adjacency_gap: float = 0.004, seed: int = 0, active: int = 64) -> SelfCollision | None:
    """A :class:`SelfCollision` for ``hand``, or None when the hand has no primitives."""
    if not hand.has_link_primitives:
        return None
    with torch.no_grad():
        state = hand.forward(hand.make_pose(batch_size=1))
        if state.link_transforms is None:
            return None
        pts = state.surface_points
        d = hand.primitive_distances(pts, state.link_transforms)[0]  # (M, P)
    prim_link = hand.primitive_links  # (M,)
    point_link = hand.surface_links  # (P,)
    L = len(hand.link_names)
    # closest approach of link a's points to link b's primitives, both directions
    gap = torch.full((L, L), float("inf"), dtype=d.dtype, device=d.device)
    for m in range(d.shape[0]):
        b = int(prim_link[m])
        per_link = torch.full((L,), float("inf"), dtype=d.dtype, device=d.device)
        per_link = per_link.scatter_reduce(0, point_link, d[m], reduce="amin")
        gap[:, b] = torch.minimum(gap[:, b], per_link)
    gap = torch.minimum(gap, gap.T)
    adjacent = gap < adjacency_gap
    adjacent |= torch.eye(L, dtype=torch.bool, device=d.device)
    q = torch.as_tensor(
        farthest_point_indices(pts[0].double().cpu().numpy(), min(num_points, pts.shape[1]), seed=seed),
        device=hand.device,
    )
    mask = ~adjacent[prim_link][:, point_link[q]]  # (M, Q)
    if not bool(mask.any()):
        return None
    return SelfCollision(hand, q, mask, active=active)
