"""Nearest hand point by aligned distance, pruned by clusters of hand points.

:func:`~cmt_core.maps.contact.nearest_hand_point` compares every object point with every
hand point: B·N·P aligned distances (64 poses × 512 points × 1024 hand points is 33 M),
which is most of a recovery step on CPUs. This search gets the same answer from a few
clusters per object point:

1. The hand's surface points are split once into spatially compact clusters of at most
   ``cluster_size`` points (recursive median splits of the open hand, within each part, so
   a cluster stays on one phalanx however the fingers bend).
2. Per pose, each cluster gets a bounding sphere from the current points (centre = mean,
   radius = farthest member), so the bound holds for rigid and skinned hands alike.
3. The aligned distance D = r·exp(γ(1 − cos θ)) of any member is at least
   (d − ρ)·exp(γ(1 − cos max(0, φ − α))), d the distance to the sphere's centre, ρ its
   radius, φ the angle between the normal and the centre, α = asin(ρ/d) the sphere's
   angular radius. That lower bound ranks the clusters, and the exact D is computed for
   the members of the ``candidates`` best-ranked ones.
4. The result is exact where the best D found is ≤ the lower bound of the next cluster
   (no unexamined point can beat it). Rows where it is not go on to the next clusters in
   order of bound until it is, except rows where both exceed ``cutoff``: their contact
   c = exp(−(D/σ)²) is below exp(−(cutoff/σ)²) (1e-7 at the default 4 σ) whichever hand
   point is taken. For the same reason, rows whose every cluster's bound exceeds
   ``cutoff`` are not examined at all (they take a member of the nearest cluster).

Shapes: object points and normals (B, N, 3), hand points (B, P, 3); result (B, N) int64
indices into the P hand points, as :func:`nearest_hand_point` returns.
"""

from __future__ import annotations

import torch
from torch import Tensor

from .contact import CONTACT_GAMMA, CONTACT_SIGMA, broadcast_clouds

#: default cutoff (m) beyond which the exact nearest point no longer matters (4 σ)
FAR_CUTOFF = 4 * CONTACT_SIGMA


def _median_splits(points: Tensor, index: Tensor, size: int, out: list[Tensor]) -> None:
    """Split ``index`` (into ``points``) along its longest axis until ≤ ``size`` remain."""
    if index.numel() <= size:
        out.append(index)
        return
    sub = points[index]
    axis = int((sub.amax(0) - sub.amin(0)).argmax())
    order = index[sub[:, axis].argsort()]
    half = order.numel() // 2
    _median_splits(points, order[:half], size, out)
    _median_splits(points, order[half:], size, out)


class ClusteredNearest:
    """Exact nearest-hand-point search for one hand's surface points (see module docstring).

    rest_points: (P, 3) the hand's surface points in one pose (the open hand); labels: (P,)
    part (or link) of each point, or None; clusters never mix labels.
    """

    def __init__(
        self,
        rest_points: Tensor,
        labels: Tensor | None = None,
        *,
        cluster_size: int = 32,
        candidates: int = 3,
        cutoff: float = FAR_CUTOFF,
        gamma: float = CONTACT_GAMMA,
    ):
        rest = rest_points.detach().cpu().float()
        if rest.ndim != 2 or rest.shape[-1] != 3 or rest.shape[0] == 0:
            raise ValueError(f"rest points must be (P, 3) with P > 0, got {tuple(rest_points.shape)}")
        p = rest.shape[0]
        labels = torch.zeros(p, dtype=torch.long) if labels is None else labels.detach().cpu().long()
        groups: list[Tensor] = []
        for label in labels.unique():
            _median_splits(rest, torch.nonzero(labels == label).flatten(), cluster_size, groups)
        width = max(g.numel() for g in groups)
        # pad each cluster with copies of its first member: a copy never changes a minimum
        members = torch.stack([torch.cat([g, g[:1].expand(width - g.numel())]) for g in groups])
        self.members = members.to(rest_points.device)  #: (K, S) hand point index of each slot
        self.num_points = p
        self.candidates = int(min(candidates, len(groups)))
        self.cutoff = float(cutoff)
        self.gamma = float(gamma)
        #: share of rows of the last call that needed more than the first clusters
        self.last_fallback_fraction = 0.0

    @property
    def num_clusters(self) -> int:
        return int(self.members.shape[0])

    def __call__(self, object_points: Tensor, object_normals: Tensor, hand_points: Tensor) -> Tensor:
        o, n, h = broadcast_clouds(object_points, object_normals, hand_points)
        if h.shape[1] != self.num_points:
            raise ValueError(f"expected {self.num_points} hand points, got {h.shape[1]}")
        with torch.no_grad():
            return self._search(o, n, h)

    def _lower_bound(self, o: Tensor, n: Tensor, centre: Tensor, radius: Tensor) -> Tensor:
        """(B, N, K) lower bound of D over each cluster's bounding sphere.

        r ≥ d − ρ (d the distance to the centre), and the angle θ between the normal and a
        point of the sphere is at least φ − α (φ the angle to the centre, α = asin(ρ/d) the
        sphere's angular radius), so D ≥ (d − ρ)·exp(γ(1 − cos max(0, φ − α))).
        """
        ct = centre.transpose(1, 2)
        d2 = (o * o).sum(-1, keepdim=True) + (centre * centre).sum(-1)[:, None] - 2 * torch.bmm(o, ct)
        d = d2.clamp_min(1e-18).sqrt_()
        along = torch.bmm(n, ct) - (n * o).sum(-1, keepdim=True)  # n·(c − o)
        rho = radius[:, None]
        cos_phi = (along / d).clamp_(-1, 1)
        alpha = torch.asin((rho / d).clamp_(max=1))
        theta = (torch.acos(cos_phi) - alpha).clamp_min_(0)
        return (d - rho).clamp_min_(0) * torch.exp(self.gamma * (1 - torch.cos(theta)))

    def _search(self, o: Tensor, n: Tensor, h: Tensor) -> Tensor:
        b, num_o, _ = o.shape
        k, s = self.members.shape
        m = self.candidates
        members = self.members.to(h.device)
        centre0 = o.mean(dim=(0, 1), keepdim=True)
        o, h = o - centre0, h - centre0
        hc = h[:, members]  # (B, K, S, 3)
        centre = hc.mean(2)  # (B, K, 3)
        radius = (hc - centre[:, :, None]).norm(dim=-1).amax(-1)  # (B, K)
        bound = self._lower_bound(o, n, centre, radius).reshape(b * num_o, k)
        # one row per cluster: (x, y, z, |h|²) of each member, so a gather is one row copy, and
        # with q = [[−2o, n], [1, 0]] one product gives |h|² − 2 h·o and h·n per candidate
        table = torch.cat([hc, (hc * hc).sum(-1, keepdim=True)], dim=-1).reshape(b * k, s * 4)
        flat_o, flat_n = o.reshape(-1, 3), n.reshape(-1, 3)
        rows_total = b * num_o
        oo = (flat_o * flat_o).sum(-1)
        query = torch.zeros(rows_total, 4, 2, dtype=o.dtype, device=o.device)
        query[:, :3, 0] = -2 * flat_o
        query[:, 3, 0] = 1
        query[:, :3, 1] = flat_n
        no = (flat_n * flat_o).sum(-1)
        pose_of_row = torch.arange(b, device=o.device).repeat_interleave(num_o)
        best = torch.full((rows_total,), float("inf"), dtype=o.dtype, device=o.device)

        def examine(active: Tensor, clusters: Tensor, next_bound: Tensor) -> Tensor:
            """Exact D over the members of ``clusters`` (R, m') of rows ``active`` (R,);
            update best / winner; return (R,) bool: the row's answer is final."""
            flat = (pose_of_row[active, None] * k + clusters).reshape(-1)
            cand = table.index_select(0, flat).view(active.numel(), clusters.shape[1] * s, 4)
            prod = torch.bmm(cand, query[active])  # (R, C, 2), C = m'·S
            r = (prod[..., 0] + oo[active, None]).clamp_min_(1e-18).sqrt_()
            cos = (prod[..., 1] - no[active, None]).div_(r)
            dist = r.mul_(torch.exp_(cos.mul_(-self.gamma).add_(self.gamma)))  # r·exp(γ(1 − cos))
            found, slot = dist.min(-1)
            better = found < best[active]
            rows = active[better]
            best[rows] = found[better]
            cluster = clusters[better].gather(1, (slot[better] // s)[:, None])[:, 0]
            winner[rows] = members[cluster, slot[better] % s]
            cur = best[active]
            return (cur <= next_bound) | ((cur > self.cutoff) & (next_bound > self.cutoff))

        # rows whose every cluster lies beyond the cutoff need no exact distance: any hand
        # point gives c < exp(−(cutoff/σ)²); they take the first member of their nearest
        # cluster (a third or more of the rows in a recovery, where the hand covers one side)
        nearest_bound, nearest_cluster = bound.min(dim=-1)
        winner = members[nearest_cluster, 0]
        active = torch.nonzero(nearest_bound <= self.cutoff).flatten()
        bound = bound[active]
        # round one: the m clusters of least bound per row (a partial sort)
        if m < k:
            low, order = bound.topk(m + 1, dim=-1, largest=False)
            done = examine(active, order[:, :m], low[:, m])
        else:
            done = examine(active, torch.arange(k, device=o.device).expand(active.numel(), k), best.new_full((active.numel(),), float("inf")))
        self.last_fallback_fraction = float((~done).float().sum() / max(1, rows_total))
        left = ~done
        active, bound = active[left], bound[left]
        # the few rows left: all clusters in order of bound, m at a time, until none can win
        if active.numel():
            if m < k:  # the clusters already examined sort first (ties may rank otherwise)
                bound.scatter_(1, order[left, :m], -1.0)
            sorted_bound, order = bound.sort(dim=-1)
            sorted_bound = torch.cat([sorted_bound, sorted_bound.new_full((active.numel(), 1), float("inf"))], dim=-1)
            for start in range(m, k, m):
                stop = min(start + m, k)
                done = examine(active, order[:, start:stop], sorted_bound[:, stop])
                active, order, sorted_bound = active[~done], order[~done], sorted_bound[~done]
                if active.numel() == 0:
                    break
        return winner.view(b, num_o)


def clustered_search_for(hand, *, cluster_size: int = 32, candidates: int = 3) -> ClusteredNearest:
    """A :class:`ClusteredNearest` for a :class:`~cmt_core.hands.model.HandModel` (open pose, parts)."""
    with torch.no_grad():
        rest = hand.forward(hand.make_pose(batch_size=1)).surface_points[0]
    return ClusteredNearest(rest, hand.surface_parts, cluster_size=cluster_size, candidates=candidates)


__all__ = ["ClusteredNearest", "clustered_search_for", "FAR_CUTOFF"]
