"""Correspondence prior: the template's maps carried onto the target's points.

Shape letters: B batch, n template points, N target points, J = 16 parts, k neighbours.

The objects of a category share a canonical frame (axes, bounding-box centre at the
origin), and their sizes differ. In the **normalised frame** each cloud's axis-aligned
bounding box is centred at the origin and scaled to half-extent 1 on every axis, so the
handle of a tall mug and of a squat one land near each other. Each target point takes the
inverse-distance-weighted mean of the maps of its ``k`` nearest template points there:

* contact (1 channel) in [0, 1];
* part probabilities (J channels, the weighted mean of one-hot parts);
* direction (3 channels, the weighted mean, renormalised);
* distance (1 channel): the normalised-frame distance to the nearest template point, which
  tells the network where the carried maps are trustworthy.

The prior needs no learning; it is what :mod:`benchmarks` call the normalised
nearest-template copy, and the model reads it as input channels of the target branch
(``ModelConfig.prior``), so template information reaches every target point directly
instead of only through the bottleneck tokens.
"""

from __future__ import annotations

from typing import Mapping

import torch
from torch import Tensor

from ..maps.kinds import map_kind

#: the channel of the distance to the nearest template point, after the carried maps'
#: (each map carries its kind's condition channels, :mod:`cmt_core.maps.kinds`)
DISTANCE_CHANNELS = 1


def normalise_cloud(points: Tensor, eps: float = 1e-3) -> Tensor:
    """(B, n, 3) metres -> (B, n, 3): bounding-box centre at 0, half-extent 1 per axis.

    ``eps`` (metres) bounds the half-extent from below, so a flat cloud does not blow up.
    """
    lo = points.amin(dim=-2, keepdim=True)
    hi = points.amax(dim=-2, keepdim=True)
    return (points - (lo + hi) / 2) / ((hi - lo) / 2).clamp(min=eps)


def correspondence(template_points: Tensor, target_points: Tensor, k: int = 3, normalise: bool = True) -> tuple[Tensor, Tensor, Tensor]:
    """Nearest template points of each target point.

    template_points (B, n, 3), target_points (B, N, 3) -> indices (B, N, k) into the template,
    weights (B, N, k) summing to 1 (inverse distance), nearest distance (B, N) in the frame
    used (normalised unless ``normalise`` is False, then metres).
    """
    if template_points.shape[0] != target_points.shape[0]:
        raise ValueError(f"template batch {template_points.shape[0]} != target batch {target_points.shape[0]}")
    k = max(1, min(int(k), template_points.shape[-2]))
    a, b = (normalise_cloud(template_points), normalise_cloud(target_points)) if normalise else (template_points, target_points)
    dist = torch.cdist(b, a)  # (B, N, n)
    d, idx = dist.topk(k, dim=-1, largest=False)
    w = 1.0 / (d + 1e-3)
    return idx, w / w.sum(-1, keepdim=True), d[..., 0]


def _gather(values: Tensor, idx: Tensor) -> Tensor:
    """values (B, n, C), idx (B, N, k) -> (B, N, k, C)."""
    b, n_tgt, k = idx.shape
    flat = idx.reshape(b, n_tgt * k, 1).expand(-1, -1, values.shape[-1])
    return values.gather(1, flat).reshape(b, n_tgt, k, values.shape[-1])


def carry_maps(template_maps: Mapping[str, Tensor], idx: Tensor, weights: Tensor) -> dict[str, Tensor]:
    """The template's stored-form maps carried onto the target as prior channels: the
    weighted mean of the neighbours' condition channels, finished as the kind says.

    template_maps: ``contact`` (B, n), ``part`` (B, n) int64, ``direction`` (B, n, 3) (any
    subset, or any registered kind) -> ``contact`` (B, N, 1), ``part`` (B, N, J)
    probabilities, ``direction`` (B, N, 3) unit.
    """
    out: dict[str, Tensor] = {}
    w = weights[..., None]
    for name, value in template_maps.items():
        kind = map_kind(name)
        src = kind.as_input(value, weights.dtype)
        out[name] = kind.finish_carry((_gather(src, idx) * w).sum(-2))
    return out


def prior_channels(template_points: Tensor, template_maps: Mapping[str, Tensor], target_points: Tensor,
                   maps: tuple[str, ...], k: int = 3) -> Tensor:
    """(B, N, the maps' channels + 1): the carried ``maps`` and the distance channel.

    A template batch of 1 is shared by every target.
    """
    b = target_points.shape[0]
    if template_points.shape[0] == 1 and b > 1:
        template_points = template_points.expand(b, -1, -1)
        template_maps = {m: v.expand(b, *v.shape[1:]) for m, v in template_maps.items()}
    idx, w, nearest = correspondence(template_points, target_points, k)
    carried = carry_maps({m: template_maps[m] for m in maps}, idx, w)
    return torch.cat([carried[m] for m in maps] + [nearest[..., None]], dim=-1)


def prior_width(maps: tuple[str, ...]) -> int:
    """Channels :func:`prior_channels` gives for ``maps``."""
    return sum(map_kind(m).channels for m in maps) + DISTANCE_CHANNELS
