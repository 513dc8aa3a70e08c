"""The recovery energy (paper Eq. L_syn and A.2), for any :class:`HandModel`.

E = λ_cont·E_cont + λ_dir·E_dir + λ_h·(λ_pen·E_pen + λ_q·E_q + λ_dis·E_dis)

- E_cont = Σ_i (ĉ_i − c̄_i(q))² over the object points in use (sum, not mean, so that a
  few hundred contact points weigh against the hand terms).
- E_dir = Σ_i w_i (1 − cos(d̂_i, d̄_i(q))), with d̄_i the unit vector from o_i to the
  current centre of part p̂_i, and w_i = ĉ_i on reliable points (0 elsewhere).
- E_pen = Σ_h ReLU(−ς(h)) over hand surface points, ς the object's signed distance, in cm.
- E_q = ‖ReLU(θ − θ_upper) + ReLU(θ_lower − θ)‖².
- E_dis = Σ_j ReLU(min_{h ∈ part j} ς(h) − 5 mm) in cm, over the parts j the maps put in
  contact at reliable points: the paper's "keypoints closer to the object" read for any
  hand as the closest surface point of each part that should touch (fixed keypoints on a
  large part such as a palm need not touch, and the maps say which parts must).

The ``"physics"`` energy (:mod:`cmt_core.recovery.config`) adds what the simulator judges:

- E_open = Σ_o ReLU(−φ(o)) in cm over the object's points o, φ the hand's own signed
  distance (its collision primitives): the object inside the hand, which the simulator's
  penetration gate reads beside E_pen's hand inside the object (a thin handle passes
  between hand samples into a finger without E_pen seeing it);
- E_spen = Σ ReLU(−d) in cm over hand points inside links they are not adjacent to
  (:mod:`cmt_core.synthesis.self_collision`);
- E_close = Σ_j ReLU(min_{h ∈ part j} ς(h) − margin) in cm over the *closure parts*
  (every part of the hand, or its fingertips, thumb and palm), whatever the part map says:
  a hand holds an object when opposing parts press on it, and a map that names one or two
  parts would otherwise close nothing. A grasp whose filter validates fewer than
  ``min_valid_parts`` part centres is recovered from its contact map and E_close alone
  (no part or direction term): its part map is not trusted.

The three object-side terms are evaluated by :mod:`cmt_core.recovery.terms`, which computes
each value with its gradient in closed form (on two CPU threads, the backward passes of a
200-step recovery of 64 ShadowHand poses took 1.0 s instead of 1.7 s with autograd).
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass

import torch
from torch import Tensor

from ..hands.model import HandModel, HandState
from ..parts import NUM_PARTS
from ..maps.clustered_search import ClusteredNearest, clustered_search_for
from ..maps.contact import CONTACT_GAMMA, CONTACT_SIGMA
from .config import EnergyWeights
from .sdf_culling import CulledHandSDF
from .targets import RecoveryTargets, part_fallback_table
from .terms import ContactTerm, DirectionTerm, HandDepthTerms

CM = 100.0  #: metres → centimetres inside the energy
#: E_dis pulls a part only while its closest point is farther than this from the surface
#: (m): a part whose points read c > 0.5 may stand up to ~8 mm off (c = exp(−(D/σ)²))
PART_MARGIN = 0.005


@dataclass
class EnergyTerms:
    """Each term per pose, (B,), plus the weighted total."""

    total: Tensor
    contact: Tensor
    direction: Tensor
    penetration: Tensor
    joint_limits: Tensor
    distance: Tensor
    object_penetration: Tensor
    self_penetration: Tensor
    closure: Tensor

    def as_dict(self) -> dict[str, Tensor]:
        return {k: getattr(self, k) for k in TERM_NAMES}


TERM_NAMES = ("total", "contact", "direction", "penetration", "joint_limits", "distance", "object_penetration",
              "self_penetration", "closure")
#: the closure parts of ``closure_parts="distal"``: palm and the five distal phalanges
DISTAL_PARTS = (0, 3, 6, 9, 12, 15)


_SEARCHES: "weakref.WeakKeyDictionary[HandModel, ClusteredNearest]" = weakref.WeakKeyDictionary()


def _search_for(hand: HandModel) -> ClusteredNearest:
    """The hand's clustered nearest-point search, built once per hand object (its surface
    points never change; a search built on another device moves with the points)."""
    search = _SEARCHES.get(hand)
    if search is None or search.num_points != hand.num_surface_points:
        search = _SEARCHES[hand] = clustered_search_for(hand)
    return search


class RecoveryEnergy:
    """Evaluates the energy of poses against fixed targets.

    ``object_sdf``: callable (B, M, 3) → (B, M) signed distance, negative inside.
    ``point_index``: (B, S) indices of the object points to evaluate each step.
    ``cull_sdf``: skip the SDF at hand points that provably stay outside the object (same
    energy and gradient, see :mod:`cmt_core.recovery.sdf_culling`).
    ``contact_only``: (B,) bool, rows recovered without their part and direction maps.
    ``object_points``: (M, 3) object points for E_open (default: every target point).
    """

    def __init__(
        self,
        hand: HandModel,
        targets: RecoveryTargets,
        object_sdf,
        weights: EnergyWeights,
        point_index: Tensor,
        contact_threshold: float = 0.5,
        cull_sdf: bool = False,
        *,
        contact_only: Tensor | None = None,
        closure_margin: float = 0.003,
        closure_parts: str = "all",
        active_pairs: int = 96,
        object_points: Tensor | None = None,
        pair_candidates: int = 0,
    ):
        self.hand = hand
        self.sdf = object_sdf
        self._nearest: Tensor | None = None
        self._search = _search_for(hand)
        self.w = weights
        gather = lambda x: torch.gather(x, 1, point_index[..., None].expand(-1, -1, x.shape[-1])) if x.ndim == 3 else torch.gather(x, 1, point_index)
        self.points = gather(targets.points)
        self.normals = gather(targets.normals)
        self.contact = gather(targets.contact)
        self.part = None if targets.part is None else gather(targets.part)
        self.direction = None if targets.direction is None else gather(targets.direction)
        reliable = torch.ones_like(self.contact, dtype=torch.bool) if targets.reliable is None else gather(targets.reliable)
        in_contact = self.contact > contact_threshold
        if self.part is not None:
            reliable = reliable & (self.part >= 0)
        b = self.contact.shape[0]
        self.contact_only = (torch.zeros(b, dtype=torch.bool, device=self.contact.device) if contact_only is None
                             else contact_only.to(self.contact.device))
        uses_parts = (~self.contact_only).to(self.contact.dtype)[:, None]
        self.dir_weight = self.contact * reliable.to(self.contact.dtype) * uses_parts
        self._active_parts(in_contact & reliable)
        self.part_active = self.part_active & ~self.contact_only[:, None]
        self.closure_margin = float(closure_margin)
        self.closure_active = self._closure_parts(closure_parts, b) if weights.closure > 0 else torch.zeros_like(
            self.part_active)
        # fixed for all steps: which part centre each point looks at, active parts as weights
        self._centre_index = None if self.part is None else self.part.clamp_min(0)[..., None].expand(-1, -1, 3)
        self._active_weight = self.part_active.to(self.contact.dtype)
        self._closure_weight = self.closure_active.to(self.contact.dtype)
        self.hand_sdf = CulledHandSDF(
            object_sdf, hand.surface_parts.to(self.part_active.device), self.part_active | self.closure_active, cull_sdf
        )
        self.object_in_hand = None
        self.self_collision = None
        if weights.object_penetration > 0 or weights.self_penetration > 0:
            from ..synthesis.self_collision import ObjectInHand, self_collision_for

            if weights.object_penetration > 0:
                pts = targets.points[0] if object_points is None else object_points
                self.object_in_hand = ObjectInHand(hand, pts.to(hand.device, hand.dtype), active=active_pairs,
                                                 candidates=pair_candidates)
            if weights.self_penetration > 0:
                self.self_collision = self_collision_for(hand, active=active_pairs)

    def _closure_parts(self, which: str, b: int) -> Tensor:
        """(B, J) bool: the parts E_close pulls (parts the hand lacks map to the nearest it has)."""
        mask = self.hand.part_mask.to(self.contact.device)
        if which == "all":
            chosen = mask.clone()
        else:
            table = part_fallback_table(mask)
            chosen = torch.zeros_like(mask)
            for j in DISTAL_PARTS:
                if int(table[j]) >= 0:
                    chosen[int(table[j])] = True
        return chosen[None].expand(b, -1)

    def _active_parts(self, usable: Tensor) -> None:
        """Which hand parts the distance term pulls onto the object: (B, J) bool.

        A part is active when at least two reliable in-contact points carry its label (any
        part of the hand's surface when there is no part map).
        """
        b = usable.shape[0]
        if self.part is None:
            self.part_active = self.hand.part_mask[None].expand(b, -1) & usable.any(-1, keepdim=True)
            return
        idx = self.part.clamp_min(0)
        counts = torch.zeros(b, NUM_PARTS, dtype=torch.long, device=idx.device)
        counts.scatter_add_(1, idx, (usable & (self.part >= 0)).long())
        self.part_active = counts >= 2

    def __call__(self, pose: Tensor, refresh: bool = True) -> tuple[EnergyTerms, HandState]:
        """Energy of (B, 9 + D) poses.

        ``refresh=False`` reuses the nearest hand point of each object point found at the
        last refresh: the assignment moves slowly over a few steps, the search (exact, by
        :class:`~cmt_core.maps.clustered_search.ClusteredNearest`) is the costliest part of
        a step, and the gradient for a fixed assignment is exact.
        """
        hand, w = self.hand, self.w
        state = hand.forward(pose)
        hand_pts = state.surface_points
        if refresh or self._nearest is None or self._nearest.shape[0] != pose.shape[0]:
            self._nearest = self._search(self.points, self.normals, hand_pts)
        matched = torch.gather(hand_pts, 1, self._nearest[..., None].expand(-1, -1, 3))  # (B, S, 3)
        e_cont = ContactTerm.apply(matched, self.points, self.normals, self.contact, CONTACT_GAMMA, CONTACT_SIGMA)

        if self.part is not None and self.direction is not None:
            centres = torch.gather(state.part_centres, 1, self._centre_index)  # (B, S, 3)
            e_dir = DirectionTerm.apply(centres, self.points, self.direction, self.dir_weight)
        else:
            e_dir = torch.zeros_like(e_cont)

        sd_hand = self.hand_sdf(hand_pts)
        e_pen, e_dis = HandDepthTerms.apply(
            sd_hand, hand.surface_parts, self._active_weight.to(sd_hand.dtype), PART_MARGIN, CM, NUM_PARTS
        )
        zero = torch.zeros_like(e_pen)
        e_close = zero
        if w.closure > 0:
            _, e_close = HandDepthTerms.apply(
                sd_hand, hand.surface_parts, self._closure_weight.to(sd_hand.dtype), self.closure_margin, CM, NUM_PARTS
            )
        e_open = zero
        if self.object_in_hand is not None:
            if refresh:
                self.object_in_hand.refresh(state)
            elif self.object_in_hand.candidates:
                self.object_in_hand.refresh_active(state)
            e_open = self.object_in_hand(state) * CM
        e_spen = zero
        if self.self_collision is not None:
            if refresh:
                self.self_collision.refresh(state)
            e_spen = self.self_collision(state) * CM

        lo, hi = hand.joint_limits
        q = hand.split_pose(pose, "6d")[2]
        e_q = (torch.relu(q - hi) + torch.relu(lo - q)).pow(2).sum(-1)

        total = w.contact * e_cont + w.direction * e_dir + w.hand * (
            w.penetration * e_pen + w.joint_limits * e_q + w.distance * e_dis
            + w.object_penetration * e_open + w.self_penetration * e_spen + w.closure * e_close
        )
        return EnergyTerms(total, e_cont, e_dir, e_pen, e_q, e_dis, e_open, e_spen, e_close), state
