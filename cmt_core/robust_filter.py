"""Robust filter (paper Sec. 3.3, Eq. solve_joint): reliable points and part centres.

For each part j, with the object points x_i labelled j and their unit directions d_i, the
centre Ĵ_j is the point nearest (least squares) to all the lines x_i + t·d_i:

    A = Σ (I − d dᵀ),   b = Σ (I − d dᵀ) x,   Ĵ = A⁺ b        (Moore-Penrose pseudo-inverse)

Rules, all in metres or degrees and chosen by measurement (``benchmarks/measure_map_
constants.py filter``; figures in :class:`FilterConfig`):

- only points with contact ≥ ``min_contact`` take part (a map's part and direction are
  meaningless where the hand is not); the other points are never reliable;
- **ray rule** (beyond the paper): a point whose ray misses Ĵ by more than ``max_angle_deg``
  (angle between d_i and Ĵ − x_i) is an outlier and Ĵ is solved again without it (a few
  rounds). The paper's two rules test distances from x_i to Ĵ, which catch a wrong *part
  label* but not a wrong *direction* at a point that sits near its part; least squares is
  pulled by every such ray, so without this rule 30% random directions move Ĵ by ~1 cm;
- **rule (i)** drop part j when the mean ‖x_i − Ĵ_j‖ over its points exceeds ``tau_a``, or
  when fewer than ``min_inlier_fraction`` of its points pass the ray rule (its directions
  are mostly noise), or when it has fewer than ``min_points`` inliers, or when its
  directions are nearly parallel (smallest eigenvalue of A / count < ``min_spread``: the
  depth of Ĵ along them is then undetermined);
- **rule (ii)** drop point i when ‖x_i − Ĵ‖ > ``tau_b``.

Shapes: points (N, 3) or (B, N, 3); parts (B, N) ids or (B, N, J) scores; directions
(B, N, 3); contact (B, N). Results: reliable (B, N), part centres (B, J=16, 3), part valid (B, J).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import torch
from torch import Tensor

from .parts import NUM_PARTS

if TYPE_CHECKING:
    from .maps.object_maps import ObjectMaps


@dataclass(frozen=True)
class FilterConfig:
    """Thresholds of the robust filter (metres, degrees). Defaults measured, see module doc."""

    #: rule (i): largest mean distance from a part's points to its centre. Exact maps of 24
    #: synthetic grasps on 8 YCB objects (palm 8.5 × 8.5 × 2 cm box, phalanges capsules of
    #: r ≈ 1 cm; points with c ≥ 0.5): mean ≤ 0.038 m for the palm, ≤ 0.019 m for phalanges.
    #: A part whose rays are near-parallel and noisy sends Ĵ far away and fails this rule.
    #: (Random directions do not: their least-squares Ĵ sits among the points, mean 0.010 m;
    #: the ray rule and ``min_inlier_fraction`` catch those: dropped in 100% of grasps.)
    tau_a: float = 0.06
    #: rule (ii): largest distance from one point to its part's centre. Exact maps: ≤ 0.064 m
    #: (palm corners), ≤ 0.030 m (phalanges); a point labelled with a part that touches the
    #: object elsewhere lies farther.
    tau_b: float = 0.08
    #: ray rule: largest angle between a point's direction and the way to its part's centre.
    #: With 10° Gaussian angular noise on every direction ≥ 99% of the points pass; a random
    #: direction passes with probability (1 − cos 30°)/2 ≈ 7% (measured: 7%). With 30% random
    #: directions the centres are then recovered within 0.12 mm (median; max 1.7 mm), against
    #: 4.4 mm (max 14 mm) with the paper's two rules alone.
    max_angle_deg: float = 30.0
    #: points below this contact value are ignored: c = 0.5 is D ≈ 8 mm (σ = 1 cm)
    min_contact: float = 0.5
    #: rule (i): least share of a part's points that must pass the ray rule
    min_inlier_fraction: float = 0.5
    #: a part needs this many inlier points (two rays already meet in a point)
    min_points: int = 2
    #: smallest eigenvalue of A per point below which the rays are called parallel
    #: (≈ half the squared spread angle in radians: 0.005 ≈ 6°)
    min_spread: float = 0.005
    #: rounds of (solve, drop ray outliers)
    iterations: int = 4
    #: two-ray hypotheses per part for the consensus start (0: start from plain least squares)
    hypotheses: int = 32
    #: seed of the hypothesis draw (the filter is deterministic)
    seed: int = 0


@dataclass
class FilterResult:
    """What the robust filter keeps."""

    reliable: Tensor  #: (B, N) bool: points to use in grasp recovery
    part_centres: Tensor  #: (B, J, 3) estimated centres Ĵ (zeros where not valid)
    part_valid: Tensor  #: (B, J) bool
    mean_distance: Tensor  #: (B, J) mean ‖x − Ĵ‖ of the part's inliers, metres (inf if none)
    num_points: Tensor  #: (B, J) int64 inlier points per part


def _dot3(a: Tensor, b: Tensor) -> Tensor:
    """Dot product over a last axis of 3 (component arithmetic: much faster than .sum(-1) on CPU)."""
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1] + a[..., 2] * b[..., 2]


def solve_part_centres(points: Tensor, directions: Tensor, weights: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """Least-squares meeting point of the rays of each part (the paper's Ĵ = A⁺b), batched.

    points (B, N, 3), directions (B, N, 3) (normalised here), weights (B, N, J) ≥ 0 (a
    one-hot part assignment times a point mask). Returns centres (B, J, 3), the smallest
    eigenvalue of A divided by the weight sum (B, J) (0 = parallel rays) and the weight sum
    (B, J). Computed in float64.
    """
    x = points.double()
    d = directions.double()
    d = d / torch.sqrt(_dot3(d, d)).clamp_min(1e-12).unsqueeze(-1)
    w = weights.double()
    b, n, j = w.shape
    eye = torch.eye(3, dtype=torch.float64, device=x.device)
    proj = eye - d.unsqueeze(-1) * d.unsqueeze(-2)  # (B, N, 3, 3)
    proj_x = x - d * _dot3(d, x).unsqueeze(-1)  # (I − d dᵀ) x, (B, N, 3)
    wt = w.transpose(1, 2)  # (B, J, N)
    a = torch.bmm(wt, proj.reshape(b, n, 9)).view(b, j, 3, 3)
    rhs = torch.bmm(wt, proj_x)  # (B, J, 3)
    centres = (torch.linalg.pinv(a) @ rhs.unsqueeze(-1)).squeeze(-1)
    count = w.sum(1)
    lam_min = torch.linalg.eigvalsh(a)[..., 0]
    spread = torch.where(count > 0, lam_min / count.clamp_min(1e-12), torch.zeros_like(count))
    return centres, spread, count


def _consensus_centres(
    x: Tensor, d: Tensor, ids: Tensor, weights: Tensor, active: Tensor, cos_max: float, config: FilterConfig
) -> Tensor:
    """Starting centres (B, J, 3) by consensus: the best of ``hypotheses`` two-ray meeting points.

    For each part, pairs of its points are drawn (seeded); the meeting point of each pair's
    rays is scored by how many of the part's points pass the ray and distance rules, and the
    best one per part starts the least-squares rounds. Plain least squares over all points
    would start from a centre dragged by every outlier ray.
    """
    b, n, j = weights.shape
    h = config.hypotheses
    gen = torch.Generator(device="cpu").manual_seed(config.seed)
    rows = weights.permute(0, 2, 1).reshape(b * j, n).float().cpu()
    rows[rows.sum(1) <= 0] = 1.0  # parts without points: any draw, scored 0 anyway
    pick = torch.multinomial(rows, 2 * h, replacement=True, generator=gen).to(x.device).view(b, j * h * 2)
    xp = torch.gather(x, 1, pick.unsqueeze(-1).expand(-1, -1, 3)).view(b, j, h, 2, 3).double()
    dp = torch.gather(d, 1, pick.unsqueeze(-1).expand(-1, -1, 3)).view(b, j, h, 2, 3).double()  # unit
    eye = torch.eye(3, dtype=torch.float64, device=x.device)
    proj = eye - dp.unsqueeze(-1) * dp.unsqueeze(-2)  # (B, J, H, 2, 3, 3)
    a = proj.sum(3)
    rhs = (proj @ xp.unsqueeze(-1)).squeeze(-1).sum(3)
    hyp = (torch.linalg.pinv(a) @ rhs.unsqueeze(-1)).squeeze(-1).to(x.dtype)  # (B, J, H, 3)
    # score every hypothesis at once: its part's points that pass the rules
    hyp_t = hyp.permute(0, 2, 1, 3)  # (B, H, J, 3)
    target = torch.gather(hyp_t, 2, ids[:, None, :, None].expand(-1, h, -1, 3))  # (B, H, N, 3)
    to_centre = target - x.unsqueeze(1)
    dist = torch.sqrt(_dot3(to_centre, to_centre))
    cos = _dot3(to_centre, d.unsqueeze(1)) / dist.clamp_min(1e-12)
    ok = (active.unsqueeze(1) & (cos >= cos_max) & (dist <= config.tau_b)).to(weights.dtype)  # (B, H, N)
    score = torch.bmm(ok, weights)  # (B, H, J)
    best = score.argmax(dim=1)  # (B, J)
    return torch.gather(hyp, 2, best[:, :, None, None].expand(-1, -1, 1, 3)).squeeze(2)


def _part_ids(parts: Tensor) -> Tensor:
    if parts.is_floating_point():
        if parts.shape[-1] != NUM_PARTS:
            raise ValueError(f"part scores must end in {NUM_PARTS} channels, got {tuple(parts.shape)}")
        return parts.argmax(-1)
    return parts.long()


def robust_filter(
    points: Tensor,
    parts: Tensor,
    directions: Tensor,
    contact: Tensor | None = None,
    *,
    part_mask: Tensor | None = None,
    config: FilterConfig = FilterConfig(),
) -> FilterResult:
    """Reliable points and part centres from (predicted) maps; see the module docstring.

    ``part_mask`` (J,) bool: parts the target hand has; points labelled with other parts
    are never reliable. ``contact`` ``None`` treats every point as in contact.
    """
    with torch.no_grad():
        ids = _part_ids(parts)
        if ids.ndim == 1:
            ids = ids.unsqueeze(0)
        b = max(ids.shape[0], directions.shape[0] if directions.ndim == 3 else 1)
        x = points if points.ndim == 3 else points.unsqueeze(0)
        x = x.expand(b, -1, -1)
        d = directions if directions.ndim == 3 else directions.unsqueeze(0)
        d = d.expand(b, -1, -1).to(x.dtype)
        ids = ids.expand(b, -1)
        n = x.shape[1]
        if d.shape[1] != n or ids.shape[1] != n:
            raise ValueError(f"points ({n}), parts ({ids.shape[1]}) and directions ({d.shape[1]}) disagree in N")
        if ids.numel() and (ids.min() < 0 or ids.max() >= NUM_PARTS):
            raise ValueError(f"part ids must be in [0, {NUM_PARTS})")

        active = torch.ones(b, n, dtype=torch.bool, device=x.device)
        if contact is not None:
            c = contact if contact.ndim == 2 else contact.unsqueeze(0)
            active &= c.expand(b, -1) >= config.min_contact
        if part_mask is not None:
            active &= part_mask.to(x.device).bool()[ids]
        bad_direction = ~torch.isfinite(d).all(-1) | (d.norm(dim=-1) < 1e-6)
        active &= ~bad_direction
        d = torch.where(bad_direction.unsqueeze(-1), torch.ones_like(d), d)
        onehot = torch.nn.functional.one_hot(ids, NUM_PARTS).to(torch.float64)  # (B, N, J)
        cos_max = math.cos(math.radians(config.max_angle_deg))

        d = d / torch.sqrt(_dot3(d, d)).clamp_min(1e-12).unsqueeze(-1)

        def residuals(centres: Tensor) -> tuple[Tensor, Tensor]:
            """Distance ‖Ĵ − x‖ and cos of the angle between d and Ĵ − x, both (B, N)."""
            target = torch.gather(centres.to(x.dtype), 1, ids.unsqueeze(-1).expand(-1, -1, 3))
            to_centre = target - x
            dist = torch.sqrt(_dot3(to_centre, to_centre))
            return dist, _dot3(to_centre, d) / dist.clamp_min(1e-12)

        def passes(centres: Tensor) -> Tensor:
            dist, cos = residuals(centres)
            return active & (cos >= cos_max) & (dist <= config.tau_b)

        if config.hypotheses > 0:
            centres = _consensus_centres(x, d, ids, onehot * active.unsqueeze(-1), active, cos_max, config)
            inlier = passes(centres)
        else:
            inlier = active.clone()
        for _ in range(max(1, config.iterations)):
            centres, spread, count = solve_part_centres(x, d, onehot * inlier.unsqueeze(-1))
            new = passes(centres)
            if torch.equal(new, inlier):
                break
            inlier = new
        centres, _, _ = solve_part_centres(x, d, onehot * inlier.unsqueeze(-1))
        inlier = passes(centres)
        _, spread, _ = solve_part_centres(x, d, onehot * inlier.unsqueeze(-1))  # spread of the kept rays
        dist, _ = residuals(centres)

        per_part = onehot * inlier.unsqueeze(-1)  # (B, N, J)
        n_in = per_part.sum(1)
        n_active = (onehot * active.unsqueeze(-1)).sum(1)
        summed = (per_part * dist.double().unsqueeze(-1)).sum(1)
        mean_dist = torch.where(n_in > 0, summed / n_in.clamp_min(1), torch.full_like(n_in, math.inf))
        valid = (
            (n_in >= config.min_points)
            & (n_in >= config.min_inlier_fraction * n_active)
            & (mean_dist <= config.tau_a)
            & (spread >= config.min_spread)
            & torch.isfinite(centres).all(-1)
        )
        if part_mask is not None:
            valid &= part_mask.to(valid.device).bool().unsqueeze(0)
        reliable = inlier & torch.gather(valid, 1, ids)
        centres = torch.where(valid.unsqueeze(-1), centres, torch.zeros_like(centres)).to(x.dtype)
        return FilterResult(
            reliable=reliable,
            part_centres=centres,
            part_valid=valid,
            mean_distance=mean_dist.to(x.dtype),
            num_points=n_in.long(),
        )


def filter_maps(
    points: Tensor,
    maps: "ObjectMaps",
    *,
    part_mask: Tensor | None = None,
    config: FilterConfig = FilterConfig(),
) -> FilterResult:
    """:func:`robust_filter` on the part, direction and contact maps of ``maps``.

    A part label of −1 (a part the target hand has no stand-in for, see
    :func:`~cmt_core.recovery.targets.remap_parts`) counts as no contact.
    """
    if maps.part is None or maps.direction is None:
        raise ValueError("the robust filter needs the part and the direction map")
    usable = maps.contact * (maps.part >= 0).to(maps.contact.dtype)
    return robust_filter(points, maps.part.clamp_min(0), maps.direction, usable, part_mask=part_mask, config=config)
