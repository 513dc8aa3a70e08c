"""Grasp quality metrics of the paper's appendix A.4, batched over B grasps.

- **Penetration depth** (mm): the paper's "maximum penetration depth from the object point
  cloud to the hand meshes": the deepest object point inside the hand, from
  ``hand.signed_distance(state, object points)``. Because N object points can straddle a
  thin finger, the deepest hand surface point inside the object (from the object's signed
  distance) is reported beside it; ``max_penetration_mm`` is the larger of the two.
- **Contact coverage** (share in [0, 1]): hand surface points within ±2 mm of the object
  surface (|object SDF| ≤ 2 mm).
- **Contact error**: the paper's "L2 distance of object contact map between the generated
  grasp and ground truth". The main figure is the per-point RMS on the 0-1 scale,
  sqrt(mean_i (c_i − c*_i)²), which does not grow with N; ``kind="l2"`` gives the plain
  Euclidean norm ‖c − c*‖₂ (= RMS·√N) and ``"mse"`` the square of the RMS.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import torch
from torch import Tensor

from .objects.sdf import ObjectSDF

COVERAGE_THRESHOLD = 0.002  #: metres, the paper's ±2 mm


def object_in_hand_depth(hand, state, object_points: Tensor) -> Tensor:
    """(B,) metres: how deep the deepest object point lies inside the hand (0 if none)."""
    sd = hand.signed_distance(state, object_points.to(state.surface_points.device, state.surface_points.dtype))
    return torch.relu(-sd).amax(dim=-1)


def hand_in_object_depth(hand_points: Tensor, object_sdf: ObjectSDF) -> Tensor:
    """(B,) metres: how deep the deepest hand point (B, P, 3) lies inside the object."""
    sd = object_sdf(hand_points)
    return torch.relu(-sd).amax(dim=-1)


def contact_coverage(
    hand_points: Tensor, object_sdf: ObjectSDF, *, threshold: float = COVERAGE_THRESHOLD,
    mask: Tensor | None = None,
) -> Tensor:
    """(B,) share of hand points (B, P, 3) within ±``threshold`` of the object surface.

    ``mask`` (P,) or (B, P) bool restricts the count to some hand points (e.g. one part).
    """
    near = (object_sdf(hand_points).abs() <= threshold).to(hand_points.dtype)
    if mask is None:
        return near.mean(dim=-1)
    m = mask.to(near.device).expand_as(near).to(near.dtype)
    return (near * m).sum(-1) / m.sum(-1).clamp_min(1)


def contact_error(
    predicted: Tensor, target: Tensor, *, kind: Literal["rms", "l2", "mse"] = "rms"
) -> Tensor:
    """(B,) distance between contact maps (B, N) and (B, N) or (N,), on the 0-1 scale."""
    diff = predicted - target.to(predicted.device, predicted.dtype)
    mse = (diff * diff).mean(dim=-1)
    if kind == "rms":
        return mse.sqrt()
    if kind == "mse":
        return mse
    if kind == "l2":
        return (diff * diff).sum(dim=-1).sqrt()
    raise ValueError(f"unknown contact error kind {kind!r}; use 'rms', 'l2' or 'mse'")


@dataclass
class GraspMetrics:
    """Metrics of B grasps on one object (tensors of shape (B,))."""

    penetration_mm: Tensor  #: paper's: deepest object point inside the hand
    hand_in_object_mm: Tensor  #: deepest hand surface point inside the object
    coverage: Tensor  #: share of hand points within ±2 mm of the object surface
    contact_error: Tensor | None = None  #: RMS to a reference contact map, when given

    @property
    def max_penetration_mm(self) -> Tensor:
        return torch.maximum(self.penetration_mm, self.hand_in_object_mm)

    def to_dicts(self) -> list[dict]:
        """One JSON-ready dict per grasp (the ``metrics`` of a grasp file)."""
        out = []
        for i in range(int(self.penetration_mm.shape[0])):
            d = {
                "penetration_mm": float(self.penetration_mm[i]),
                "hand_in_object_mm": float(self.hand_in_object_mm[i]),
                "coverage": float(self.coverage[i]),
            }
            if self.contact_error is not None:
                d["contact_error"] = float(self.contact_error[i])
            out.append(d)
        return out


def evaluate_grasps(
    hand,
    state,
    object_points: Tensor,
    object_sdf: ObjectSDF,
    *,
    contact: Tensor | None = None,
    reference_contact: Tensor | None = None,
) -> GraspMetrics:
    """All metrics for a hand state (B poses) on an object.

    ``object_points`` (N, 3): the object's sampled points (e.g. ``ObjectCloud.points``);
    ``object_sdf``: its signed distance (``ObjectCloud.sdf()``). The contact error needs the
    grasps' contact maps ``contact`` (B, N) and a ``reference_contact`` (B, N) or (N,).
    """
    with torch.no_grad():
        pen = object_in_hand_depth(hand, state, object_points) * 1000.0
        inside = hand_in_object_depth(state.surface_points, object_sdf) * 1000.0
        cov = contact_coverage(state.surface_points, object_sdf)
        err = None
        if contact is not None and reference_contact is not None:
            err = contact_error(contact, reference_contact)
    return GraspMetrics(penetration_mm=pen, hand_in_object_mm=inside, coverage=cov, contact_error=err)
