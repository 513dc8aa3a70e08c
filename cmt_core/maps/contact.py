"""Contact map (docs/maps_file.md): c_i ∈ [0, 1] from the aligned distance of o_i to the hand.

Aligned distance (GenDexGrasp, Li et al. 2023), for object point o with outward normal n and
hand surface sample h, θ the angle between n and (h − o):

    D(o) = min_h ‖h − o‖ · exp(γ (1 − cos θ))

A hand point straight out along the normal counts at its true distance; one off to the
side counts up to e^γ farther, one behind the surface (the far side of a thin object) up to
e^{2γ} farther. Contact:

    c = exp(−(D / σ)²)

Why a Gaussian, and why these constants (measured): a distal phalanx (sphere, R = 10 mm)
sampled with spacing s, as hand plugins sample their surfaces, was put in contact at 8
random points of each of 8 real YCB objects (2048 points each; box, apple, mug, plate,
hammer, scissors, can, banana). For the object points within ±2 mm of the fingertip (in
contact by the coverage metric's own rule), D is not 0 because the nearest *sample* sits a
few mm to the side:

=====  ======  ==========================  ==========================
s      γ       D of in-contact points       c = exp(−(D/1 cm)²) there
=====  ======  ==========================  ==========================
3 mm   1       median 2.7 mm, p90 4.0 mm    0.93, 0.85
4 mm   1       median 3.3 mm, p90 4.7 mm    0.90, 0.81
3 mm   2       median 3.3 mm, p90 8.6 mm    0.90, 0.48
3 mm   0.5     median 2.2 mm, p90 3.0 mm    0.95, 0.92
=====  ======  ==========================  ==========================

Object points ≥ 2 cm from the hand always had D ≥ 20 mm, so c ≤ 0.018 there. A sigmoid map
1 − 2(sigmoid(kD) − 0.5) that is ≤ 0.05 at 2 cm needs k ≥ 183 /m and is then 0.76 at
D = 2.7 mm and 0.64 at 4.0 mm: it cannot be ≈1 at sampled contacts *and* ≈0 at 2 cm, while
the Gaussian, flat at 0, can; its gradient still reaches out ~3 cm during recovery.
γ = 1 rather than GenDexGrasp's 2 (which halves c at the p90 contact point); γ = 0.5 would
be gentler still but lets a finger "touch" the far side of a thin plate: for a 3 mm plate
the far-side point has D = 3 mm·e^{2γ} = 8 mm (c = 0.51) at γ = 0.5, 22 mm (c < 0.01) at γ = 1.
Reproduce: ``python benchmarks/measure_map_constants.py contact`` (prints this table).

Shapes: object points (N, 3) or (B, N, 3), hand points (B, P, 3) or (P, 3); results (B, N).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

CONTACT_GAMMA = 1.0  #: γ of the aligned distance (dimensionless)
CONTACT_SIGMA = 0.010  #: σ of c = exp(−(D/σ)²), metres
#: max elements of one (B, n, P) block while searching the nearest hand point (no grad)
SEARCH_BLOCK = 1 << 22

#: keeps the aligned distance differentiable where a hand point sits on an object point, metres
DISTANCE_EPS = 1e-9


@dataclass(frozen=True)
class ContactConfig:
    """Constants of the contact map (defaults: measured, see module docstring)."""

    gamma: float = CONTACT_GAMMA
    sigma: float = CONTACT_SIGMA


def broadcast_clouds(object_points: Tensor, object_normals: Tensor, hand_points: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """Broadcast to object (B, N, 3), normals (B, N, 3), hand (B, P, 3)."""
    if object_points.shape[-1] != 3 or hand_points.shape[-1] != 3:
        raise ValueError(
            f"points must end in 3 coordinates: object {tuple(object_points.shape)}, hand {tuple(hand_points.shape)}"
        )
    if object_normals.shape != object_points.shape:
        raise ValueError(f"object normals {tuple(object_normals.shape)} must match points {tuple(object_points.shape)}")
    o = object_points if object_points.ndim == 3 else object_points.unsqueeze(0)
    n = object_normals if object_normals.ndim == 3 else object_normals.unsqueeze(0)
    h = hand_points if hand_points.ndim == 3 else hand_points.unsqueeze(0)
    b = max(o.shape[0], h.shape[0])
    for name, x in (("object points", o), ("hand points", h)):
        if x.shape[0] not in (1, b):
            raise ValueError(f"batch sizes differ: {name} has {x.shape[0]}, expected 1 or {b}")
    return o.expand(b, -1, -1), n.expand(b, -1, -1), h.expand(b, -1, -1)


def _aligned(diff: Tensor, normals: Tensor, gamma: float) -> Tensor:
    """‖diff‖·exp(γ(1 − cos θ)) for (..., 3) diff = h − o, differentiable, safe at 0."""
    r = torch.sqrt((diff * diff).sum(-1) + DISTANCE_EPS * DISTANCE_EPS)
    cos = (diff * normals).sum(-1) / r
    return r * torch.exp(gamma * (1.0 - cos))


def nearest_hand_point(
    object_points: Tensor, object_normals: Tensor, hand_points: Tensor, *, gamma: float = CONTACT_GAMMA
) -> Tensor:
    """(B, N) int64: index of the hand point of least aligned distance to each object point.

    Exhaustive search over all P hand points, in blocks of at most :data:`SEARCH_BLOCK`
    elements and without autograd, so memory stays bounded for large B·N·P.
    """
    o, n, h = broadcast_clouds(object_points, object_normals, hand_points)
    with torch.no_grad():
        centre = o.mean(dim=(0, 1), keepdim=True)
        o, h = o - centre, h - centre  # small coordinates: less cancellation in |o|² + |h|² − 2 o·h
        b, num_o, num_h = o.shape[0], o.shape[1], h.shape[1]
        hh = (h * h).sum(-1)  # (B, P)
        step = max(1, SEARCH_BLOCK // max(1, b * num_h))
        out = torch.empty(b, num_o, dtype=torch.int64, device=o.device)
        for s in range(0, num_o, step):
            oc, nc = o[:, s : s + step], n[:, s : s + step]
            d2 = (oc * oc).sum(-1, keepdim=True) + hh.unsqueeze(1) - 2 * torch.bmm(oc, h.transpose(1, 2))
            r = torch.sqrt(d2.clamp_min(0) + DISTANCE_EPS * DISTANCE_EPS)
            along = torch.bmm(nc, h.transpose(1, 2)) - (nc * oc).sum(-1, keepdim=True)  # n·(h − o)
            cos = (along / r).clamp(-1, 1)
            out[:, s : s + step] = (r * torch.exp(gamma * (1 - cos))).argmin(dim=-1)
    return out


def aligned_distance(
    object_points: Tensor,
    object_normals: Tensor,
    hand_points: Tensor,
    *,
    gamma: float = CONTACT_GAMMA,
    nearest: Tensor | None = None,
) -> tuple[Tensor, Tensor]:
    """Aligned distance D (B, N), metres, and the index (B, N) of the hand point attaining it.

    Differentiable w.r.t. the hand (and object) points: the minimum is found without
    autograd and D recomputed for the winner, which is exactly the gradient of the min.
    Pass ``nearest`` to reuse an index found earlier.
    """
    o, n, h = broadcast_clouds(object_points, object_normals, hand_points)
    if nearest is None:
        nearest = nearest_hand_point(o, n, h, gamma=gamma)
    sel = torch.gather(h, 1, nearest.unsqueeze(-1).expand(-1, -1, 3))  # (B, N, 3)
    return _aligned(sel - o, n, gamma), nearest


def contact_from_distance(distance: Tensor, *, sigma: float = CONTACT_SIGMA) -> Tensor:
    """c = exp(−(D/σ)²) ∈ (0, 1]: the one contact function of cmt."""
    return torch.exp(-((distance / sigma) ** 2))


def contact_map(
    object_points: Tensor,
    object_normals: Tensor,
    hand_points: Tensor,
    *,
    config: ContactConfig = ContactConfig(),
) -> Tensor:
    """Contact map (B, N) ∈ [0, 1]: ≈1 where the hand touches, ≈0 two centimetres away."""
    distance, _ = aligned_distance(object_points, object_normals, hand_points, gamma=config.gamma)
    return contact_from_distance(distance, sigma=config.sigma)
