"""The synthesis energy, in the spirit of DexGraspNet (Wang et al., ICRA 2023), for any hand.

E(q, I) = E_fc + w_dis·E_dis + w_pen·E_pen + w_spen·E_spen + w_q·E_q
          + w_pull·E_pull + w_avoid·E_avoid

with q the pose (B, 9 + D) and I the n contact indices per grasp (into the hand's contact
candidates, :mod:`cmt_core.synthesis.contacts`); x_i the contact points, metres.

- **E_fc = ‖G c‖₂** (DexGraspNet's force-closure estimate): G = [I₃ … I₃ ; [r₁]× … [r_n]×]
  is the 6×3n grasp matrix and c = (c₁ … c_n) the stacked unit *inward* object normals at the
  contacts. The normal is the object's smoothed normal field at x_i,
  n(x) = Σ_j w_j n_j / ‖Σ_j w_j n_j‖, w_j = exp(−‖x − o_j‖²/h²) over the object samples
  (o_j, n_j), h = ``NORMAL_BANDWIDTH_FACTOR`` × their median spacing: on the surface it is
  the surface normal (blended across sharp edges within h), and unlike the normal of the
  closest triangle (piecewise constant) its derivative carries the surface curvature, so
  the gradient of E_fc slides contacts around the object towards opposition — what
  DexGraspNet leaves to its ~6000 random contact switches. r_i = (x_i − o)/L: lever arms about the
  object centre o in units of the object radius L, so that the torque rows weigh as much as
  the force rows whatever the object size (DexGraspNet's objects are scaled to ~0.1 m, where
  raw metres would make torques negligible). E_fc = 0 when unit pushes at the contacts
  balance in force and torque.
- **E_dis = Σ_i ρ(ς(x_i))**, ς the object's signed distance (exact mesh distance) and ρ the
  Huber function (ρ(d) = d²/2δ for |d| < δ = ``HUBER_DELTA`` = 1 mm, |d| − δ/2 beyond):
  DexGraspNet's |d| keeps a gradient of constant size at the optimum, which with Adam's
  per-parameter normalisation drowns the much smaller E_fc gradient once the contacts sit on
  the surface, and E_fc then hardly falls.
- **E_pen** = Σ_o ReLU(−φ(o)) over object surface samples o inside the hand (φ =
  ``hand.signed_distance``, DexGraspNet's term) + Σ_h ReLU(−ς(h)) over hand samples inside
  the object (ς from a grid SDF by default, the exact one with ``penetration_sdf="mesh"``).
- **E_spen**: self-penetration, :mod:`cmt_core.synthesis.self_collision` (skipped for hands
  without per-link primitives).
- **E_q = Σ_j ReLU(θ_j − θ_upper) + ReLU(θ_lower − θ_j)**.
- **E_pull = Σ_i ρ(ReLU(min_{a ∈ A} ‖x_i − a‖ − τ))** over allowed-part samples A, τ their
  median spacing (a contact on the allowed surface is up to about τ from the nearest
  sample and must not be pulled towards it); 0 for task-free.
- **E_avoid = Σ_h ReLU(δ − min_{x ∈ X} ‖h − x‖)** over hand samples and the contacts, X
  the disallowed-part samples, δ = ``avoid_distance`` (11 mm: the contact map is ≤ 0.30 there,
  below the 0.4 above which the task filter rejects a grasp; a tighter distance with a
  stricter filter let almost no grasp through, docs/performance.md).

Weights: :class:`~cmt_core.synthesis.config.SynthesisWeights`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from scipy.spatial import cKDTree
from torch import Tensor

from ..hands.model import HandModel, HandState
from .config import SynthesisWeights
from .region import TaskRegion
from .self_collision import ObjectInHand, SelfCollision

HUBER_DELTA = 0.001  #: m, quadratic zone of the distance terms
NORMAL_NEIGHBOURS = 24  #: object samples (nearest) in the smoothed normal field
NORMAL_BANDWIDTH_FACTOR = 1.5  #: h of the smoothed normal field, × median sample spacing
MIN_NORMAL_BANDWIDTH = 0.003  #: m

TERM_NAMES = ("force_closure", "distance", "penetration", "self_penetration", "joint_limits", "part_pull", "part_avoid")


@dataclass
class SynthesisTerms:
    """Each term per grasp (B,), unweighted, plus the weighted total."""

    total: Tensor
    force_closure: Tensor
    distance: Tensor
    penetration: Tensor
    self_penetration: Tensor
    joint_limits: Tensor
    part_pull: Tensor
    part_avoid: Tensor
    #: (B,) the contact-dependent part of ``total`` (what a contact switch changes)
    contact_energy: Tensor | None = None

    def as_dict(self) -> dict[str, Tensor]:
        return {k: getattr(self, k) for k in ("total", *TERM_NAMES)}


def huber(d: Tensor, delta: float = HUBER_DELTA) -> Tensor:
    """Huber function of distances (metres): d²/2δ within δ, |d| − δ/2 beyond."""
    a = d.abs()
    return torch.where(a < delta, 0.5 * a * a / delta, a - 0.5 * delta)


def median_spacing(points: Tensor) -> float:
    """Median distance (m) from each of (N, 3) samples to its nearest other sample."""
    if points.shape[0] < 2:
        return 0.0
    tree = cKDTree(points.detach().cpu().double().numpy())
    d, _ = tree.query(points.detach().cpu().double().numpy(), k=2)
    return float(np.median(d[:, 1]))


def force_closure(points: Tensor, inward: Tensor, centre: Tensor, length: float) -> Tensor:
    """E_fc = ‖G c‖ for contacts (B, n, 3) with inward unit normals (B, n, 3) → (B,)."""
    r = (points - centre) / length
    force = inward.sum(1)
    torque = torch.cross(r, inward, dim=-1).sum(1)
    wrench = torch.cat([force, torque], dim=-1)
    return torch.sqrt((wrench * wrench).sum(-1) + 1e-12)


class SynthesisEnergy:
    """Evaluates the energy of poses and contact choices on one object.

    ``object_sdf``: exact signed distance with ``.query`` (closest normals);
    ``penetration_sdf``: callable (…, 3) → (…) used for the many hand points;
    ``object_points``: (N, 3) surface samples tested against the hand;
    ``candidates``: (C,) contact-candidate surface point indices;
    ``hand_points``: (Q,) surface point indices tested for E_pen and E_avoid.
    """

    def __init__(
        self,
        hand: HandModel,
        object_sdf,
        penetration_sdf,
        object_points: Tensor,
        object_normals: Tensor,
        region: TaskRegion,
        candidates: Tensor,
        hand_points: Tensor,
        weights: SynthesisWeights,
        self_collision: SelfCollision | None,
        avoid_distance: float,
    ):
        self.hand = hand
        self.sdf = object_sdf
        self.pen_sdf = penetration_sdf
        kw = dict(device=hand.device, dtype=hand.dtype)
        self.object_points = object_points.to(**kw)
        self.object_normals = torch.nn.functional.normalize(object_normals.to(**kw), dim=-1)
        with torch.no_grad():
            d = torch.cdist(self.object_points, self.object_points)
            d.fill_diagonal_(float("inf"))
            spacing = float(d.min(-1).values.median())
        self.bandwidth = max(MIN_NORMAL_BANDWIDTH, NORMAL_BANDWIDTH_FACTOR * spacing)
        self.centre = self.object_points.mean(0)
        self.length = float((self.object_points - self.centre).norm(dim=-1).max().clamp_min(1e-3))
        self.region = region.to(hand.device, hand.dtype)
        self.allowed = self.region.allowed_points
        self.disallowed = self.region.disallowed_points
        self._allowed_tree = _tree(self.allowed)
        self.pull_tolerance = median_spacing(self.allowed)
        self._disallowed_tree = _tree(self.disallowed)
        self._object_tree = _tree(self.object_points)
        self.candidates = candidates
        self.hand_points = hand_points
        self.w = weights
        self.self_collision = self_collision
        self.avoid_distance = float(avoid_distance)
        self.object_in_hand = ObjectInHand(hand, self.object_points)
        self._avoid_index: Tensor | None = None  #: (B, Q) nearest disallowed sample per hand point

    def refresh(self, state: HandState) -> None:
        """Re-select the active pairs of the hand-side penetration terms (no gradients)."""
        self.object_in_hand.refresh(state)
        if self.self_collision is not None:
            self.self_collision.refresh(state)
        self._avoid_index = None
        if self._disallowed_tree is not None:
            h = state.surface_points[:, self.hand_points].detach()
            _, idx = self._disallowed_tree.query(h.reshape(-1, 3).cpu().numpy(), k=1)
            self._avoid_index = torch.as_tensor(np.asarray(idx).reshape(h.shape[:-1]), device=h.device)

    # ------------------------------------------------------------------ pieces
    def contact_points(self, state: HandState, contacts: Tensor) -> Tensor:
        """(B, n) candidate indices → (B, n, 3) contact points."""
        idx = self.candidates[contacts]  # (B, n) surface indices
        return torch.gather(state.surface_points, 1, idx[..., None].expand(-1, -1, 3))

    def normal_field(self, x: Tensor) -> Tensor:
        """(B, n, 3) points → (B, n, 3) smoothed outward object normals (differentiable).

        The kernel sum runs over the ``NORMAL_NEIGHBOURS`` nearest samples (the others weigh
        less than exp(−4) beyond 2h)."""
        k = min(NORMAL_NEIGHBOURS, self.object_points.shape[0])
        _, idx = self._object_tree.query(x.detach().reshape(-1, 3).cpu().numpy(), k=k)
        idx = torch.as_tensor(np.asarray(idx).reshape(*x.shape[:-1], k), device=x.device)
        o, nrm = self.object_points[idx], self.object_normals[idx]  # (B, n, k, 3)
        d2 = ((x[..., None, :] - o) ** 2).sum(-1)
        w = torch.exp(-(d2 - d2.min(-1, keepdim=True).values.detach()) / (self.bandwidth**2))
        return torch.nn.functional.normalize((w[..., None] * nrm).sum(-2), dim=-1)

    def contact_terms(self, state: HandState, contacts: Tensor) -> dict[str, Tensor]:
        """The terms that depend on the contact choice: fc, dis, pull, avoid at contacts."""
        x = self.contact_points(state, contacts)
        dist = self.sdf(x)
        inward = -self.normal_field(x)
        out = {
            "force_closure": force_closure(x, inward, self.centre, self.length),
            "distance": dist.abs().sum(-1),
            "distance_huber": huber(dist).sum(-1),
        }
        if self.disallowed.shape[0]:
            out["part_pull"] = huber(torch.relu(self._nearest(x, self.allowed, self._allowed_tree) - self.pull_tolerance)).sum(-1)
            out["part_avoid_contacts"] = torch.relu(self.avoid_distance - self._nearest(x, self.disallowed, self._disallowed_tree)).sum(-1)
        else:
            zero = torch.zeros_like(out["distance"])
            out["part_pull"] = zero
            out["part_avoid_contacts"] = zero
        return out

    def contact_energy(self, terms: dict[str, Tensor]) -> Tensor:
        w = self.w
        return (
            w.force_closure * terms["force_closure"]
            + w.distance * terms["distance_huber"]
            + w.part_pull * terms["part_pull"]
            + w.part_avoid * terms["part_avoid_contacts"]
        )

    @staticmethod
    def _nearest(x: Tensor, targets: Tensor, tree: cKDTree) -> Tensor:
        """(B, Q, 3), (S, 3) → (B, Q) distance to the nearest target (differentiable)."""
        _, idx = tree.query(x.detach().reshape(-1, 3).cpu().numpy(), k=1)
        idx = torch.as_tensor(np.asarray(idx).reshape(x.shape[:-1]), device=x.device)
        return (x - targets[idx]).norm(dim=-1)

    # ------------------------------------------------------------------ all terms
    def __call__(self, pose: Tensor, contacts: Tensor) -> tuple[SynthesisTerms, HandState]:
        hand, w = self.hand, self.w
        state = hand.forward(pose)
        ct = self.contact_terms(state, contacts)
        pen_obj = self.object_in_hand(state)
        h = state.surface_points[:, self.hand_points]
        pen_hand = torch.relu(-self.pen_sdf(h)).sum(-1)
        e_pen = pen_obj + pen_hand
        e_spen = self.self_collision(state) if self.self_collision is not None else torch.zeros_like(e_pen)
        lo, hi = hand.joint_limits
        q = pose[:, 9:]
        e_q = (torch.relu(q - hi) + torch.relu(lo - q)).sum(-1)
        if self.disallowed.shape[0]:
            if self._avoid_index is None or self._avoid_index.shape[0] != h.shape[0]:
                near = self._nearest(h, self.disallowed, self._disallowed_tree)
            else:  # nearest samples from the last refresh (the hand moves < 1 cm in between)
                near = (h - self.disallowed[self._avoid_index]).norm(dim=-1)
            e_avoid = torch.relu(self.avoid_distance - near).sum(-1) + ct["part_avoid_contacts"]
        else:
            e_avoid = torch.zeros_like(e_pen)
        total = (
            w.force_closure * ct["force_closure"]
            + w.distance * ct["distance_huber"]
            + w.penetration * e_pen
            + w.self_penetration * e_spen
            + w.joint_limits * e_q
            + w.part_pull * ct["part_pull"]
            + w.part_avoid * e_avoid
        )
        terms = SynthesisTerms(total, ct["force_closure"], ct["distance"], e_pen, e_spen, e_q, ct["part_pull"], e_avoid,
                               contact_energy=self.contact_energy(ct).detach())
        return terms, state


def _tree(points: Tensor) -> cKDTree | None:
    return cKDTree(points.detach().cpu().double().numpy()) if points.shape[0] else None
