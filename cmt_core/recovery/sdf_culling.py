"""The object's signed distance at the hand's surface points, skipping those that stay outside.

Every recovery step reads the object's SDF at every hand surface point (64 ShadowHand poses:
65 536 lookups, a quarter of a step on two CPU threads), yet most of those points stand
centimetres off the object and add nothing to the energy: E_pen counts only points inside
(ς < 0), and E_dis only the closest point of each part the maps ask to touch.

:class:`CulledHandSDF` evaluates every point on its first call and remembers, per point, the
distance ς_ref and the position p_ref where it was last looked up. On later calls a point
that has moved by δ = |p − p_ref| is at least ς_ref − L·δ from the surface, L being the SDF's
Lipschitz constant (its ``lipschitz`` attribute, see :mod:`cmt_core.objects.sdf`). A point
whose bound is positive is not looked up, unless its part is one E_dis pulls and the point
may be that part's closest (its lower bound is within the least upper bound of the part's
points). A skipped point reads :data:`CULLED` and gets no gradient, which is exactly what
its real, positive and not least distance would give it. Every point that is looked up
renews its reference, so a point drifting towards the object is looked up again as soon as
its bound reaches zero, and no periodic full pass is needed. The energy and its gradient
are therefore those of every point evaluated (``tests/test_sdf_culling.py`` checks that a
recovery ends in the same poses to the last bit); only the work changes.

The compaction needs the number of kept points on the host, a device synchronisation on a
GPU, where a full lookup is cheap anyway: culling is used on CPU tensors only, and only for
calls of at least :data:`MIN_POINTS` points.
"""

from __future__ import annotations

import torch
from torch import Tensor

from ..vec3 import norm3

#: the value a skipped point reads: farther than any point looked up, so neither E_pen nor
#: E_dis (the least value of a part) sees it
CULLED = float("inf")
#: slack (m) on the bound, for float32 rounding of the two lookups it compares
ROUNDING_SLACK = 1e-5
#: fewer hand points than this in a call are all looked up: below it the bookkeeping costs
#: more than the lookups it saves (ShadowHand recoveries of 200 steps on two threads, culled
#: against full: 1.03× the time at 1 pose, 1.03× at 4, 0.98× at 8, 0.93× at 16, 0.75× at 64)
MIN_POINTS = 8192


class CulledHandSDF:
    """ς at hand points (B, P, 3) → (B, P), skipping points that provably do not matter.

    ``sdf``: the object's SDF, a callable (B, P, 3) → (B, P); culling needs its
    ``lipschitz`` attribute (without one, or with ``enabled=False``, every call reads every
    point). ``parts``: (P,) the part of each hand point; ``pulled``: (B, J) bool, the parts
    E_dis pulls towards the object in each pose.

    A point is looked up when its lower bound ς_ref − L·δ is ≤ 0 (it may be inside), or
    when its part is pulled and the bound is ≤ the part's least upper bound
    min_q (ς_ref(q) + L·δ_q) (it may be the part's closest point, which E_dis reads).
    """

    def __init__(self, sdf, parts: Tensor, pulled: Tensor, enabled: bool = True):
        self.sdf = sdf
        self.parts = parts
        self.pulled = pulled
        self.lipschitz = getattr(sdf, "lipschitz", None)
        self.enabled = bool(enabled) and self.lipschitz is not None
        self._ref_points: Tensor | None = None  # (B·P, 3) where each point was last looked up
        self._ref_sd: Tensor | None = None  # (B·P,) what it read there
        self._pulled: tuple[Tensor, Tensor, int] | None = None  # see _pulled_points
        self.last_kept_fraction = 1.0  #: share of points looked up by the last call

    def _pulled_points(self, b: int) -> tuple[Tensor, Tensor]:
        """(Q,) flat indices of the points of pulled parts, and (Q,) their (pose, part) bin."""
        if self._pulled is None or self._pulled[2] != b:
            index = self.parts[None].expand(b, -1)  # (B, P)
            on = self.pulled.gather(1, index).reshape(-1)
            flat = on.nonzero().squeeze(1)
            bins = (torch.arange(b, device=flat.device)[:, None] * self.pulled.shape[1] + index).reshape(-1)[flat]
            self._pulled = (flat, bins, b)
        return self._pulled[0], self._pulled[1]

    def _keep(self, moved: Tensor, b: int) -> Tensor:
        """(B·P,) bool: the points to look up, from their movement since their reference."""
        reach = self.lipschitz * moved
        low = self._ref_sd - reach
        keep = low <= ROUNDING_SLACK
        flat, bins = self._pulled_points(b)
        if flat.numel():
            # a pulled part's point may be its closest unless its lower bound exceeds the
            # least upper bound among the part's points
            low_q = low.index_select(0, flat)
            high_q = self._ref_sd.index_select(0, flat) + reach.index_select(0, flat)
            part_high = high_q.new_full((self.pulled.numel(),), float("inf")).scatter_reduce(0, bins, high_q, "amin")
            candidate = low_q <= part_high.index_select(0, bins) + ROUNDING_SLACK
            keep.index_copy_(0, flat, keep.index_select(0, flat) | candidate)
        return keep

    def __call__(self, points: Tensor) -> Tensor:
        """Signed distance (B, P) at ``points`` (B, P, 3)."""
        if not self.enabled or points.device.type != "cpu" or points[..., 0].numel() < MIN_POINTS:
            self.last_kept_fraction = 1.0
            return self.sdf(points)
        flat = points.reshape(-1, 3)
        if self._ref_points is None or self._ref_points.shape != flat.shape:
            sd = self.sdf(points)
            # copies: the references are renewed in place, the lookups' inputs must not be
            self._ref_points = flat.detach().clone()
            self._ref_sd = sd.detach().reshape(-1).clone()
            self.last_kept_fraction = 1.0
            return sd
        keep = self._keep(norm3(flat.detach() - self._ref_points), points.shape[0])
        index = keep.nonzero().squeeze(1)
        self.last_kept_fraction = index.numel() / keep.numel()
        kept = flat.index_select(0, index)
        values = self.sdf(kept[None])[0]
        self._ref_points.index_copy_(0, index, kept.detach())
        self._ref_sd.index_copy_(0, index, values.detach())
        out = flat.new_full((flat.shape[0],), CULLED).index_copy(0, index, values)
        return out.reshape(points.shape[:-1])


__all__ = ["CULLED", "CulledHandSDF"]
