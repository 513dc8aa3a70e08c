"""Grasp quality metrics of the paper's appendix A.4, batched over B grasps.

- **Penetration depth** (mm): the paper's "maximum penetration depth from the object point
  cloud to the hand meshes": the deepest object point inside the hand, from
  ``hand.signed_distance(state, object points)``. Because N object points can straddle a
  thin finger, the deepest hand surface point inside the object (from the object's signed
  distance) is reported beside it; ``max_penetration_mm`` is the larger of the two.
- **Contact coverage** (share in [0, 1]): hand surface points within ±2 mm of the object
  surface (|object SDF| ≤ 2 mm).
- **Parts in contact**: how many canonical parts have a surface point within 2 mm of the
  object surface (or inside it). The per-grasp verdict :func:`grasp_ok` asks for at least
  two, so a grasp hovering beside the object is not "ok" however little it penetrates.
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
CONTACT_PART_THRESHOLD = 0.002  #: metres: a part touches when a point of it is this close (or inside)
MIN_CONTACT_PARTS = 2  #: parts that must touch for :func:`grasp_ok` without a simulator
MAX_PENETRATION_MM = 5.0  #: deepest penetration :func:`grasp_ok` accepts, mm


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


def parts_in_contact(
    hand_points: Tensor, hand_parts: Tensor, object_sdf: ObjectSDF, *, threshold: float = CONTACT_PART_THRESHOLD
) -> Tensor:
    """(B,) int64: distinct canonical parts of hand points (B, P, 3), labelled by ``hand_parts``
    (P,), with a point whose object signed distance is at most ``threshold`` (metres)."""
    from .parts import NUM_PARTS

    near = object_sdf(hand_points) <= threshold  # (B, P): touching or inside
    parts = hand_parts.to(near.device).long()
    counts = torch.zeros(near.shape[0], NUM_PARTS, device=near.device)
    counts.index_add_(1, parts, near.to(counts.dtype))
    return (counts > 0).sum(-1)


def grasp_ok(
    penetration_mm: float,
    contact_parts: int | None,
    sim_success: bool | None = None,
    *,
    max_penetration_mm: float = MAX_PENETRATION_MM,
    min_contact_parts: int = MIN_CONTACT_PARTS,
) -> bool:
    """The per-grasp verdict ``ok``: penetration ≤ ``max_penetration_mm`` and contact.

    Contact is the simulator's verdict ``sim_success`` where one ran, else at least
    ``min_contact_parts`` canonical parts within 2 mm of the surface (:func:`parts_in_contact`).
    Without either (``contact_parts`` and ``sim_success`` both None) the grasp is not ok.
    """
    if not (penetration_mm <= max_penetration_mm):  # NaN is not ok
        return False
    if sim_success is not None:
        return bool(sim_success)
    return contact_parts is not None and int(contact_parts) >= min_contact_parts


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
    contact_parts: Tensor | None = None  #: canonical parts within 2 mm of the surface (int64)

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
                "max_penetration_mm": float(self.max_penetration_mm[i]),
                "coverage": float(self.coverage[i]),
            }
            if self.contact_error is not None:
                d["contact_error"] = float(self.contact_error[i])
            if self.contact_parts is not None:
                d["contact_parts"] = int(self.contact_parts[i])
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
        touching = parts_in_contact(state.surface_points, hand.surface_parts, object_sdf)
        err = None
        if contact is not None and reference_contact is not None:
            err = contact_error(contact, reference_contact)
    return GraspMetrics(penetration_mm=pen, hand_in_object_mm=inside, coverage=cov, contact_error=err,
                        contact_parts=touching)
