"""The recovery energy (paper Eq. L_syn and A.2), for any :class:`HandModel`.

E = λ_cont·E_cont + λ_dir·E_dir + λ_h·(λ_pen·E_pen + λ_q·E_q + λ_dis·E_dis)

- E_cont = Σ_i (ĉ_i − c̄_i(q))² over the object points in use (sum, not mean, so that a
  few hundred contact points weigh against the hand terms).
- E_dir = Σ_i w_i (1 − cos(d̂_i, d̄_i(q))), with d̄_i the unit vector from o_i to the
  current centre of part p̂_i, and w_i = ĉ_i on reliable points (0 elsewhere).
- E_pen = Σ_h ReLU(−ς(h)) over hand surface points, ς the object's signed distance, in cm.
- E_q = ‖ReLU(θ − θ_upper) + ReLU(θ_lower − θ)‖².
- E_dis = Σ_k ReLU(ς(h_k) − 1 cm) in cm: the distance to the object surface of the keypoints
  (on the hand's surface) whose part the maps put in contact at reliable points (every
  surface keypoint when there is no part map).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from ..hands.model import HandModel, HandState
from ..maps.contact import aligned_distance, contact_from_distance, nearest_hand_point
from .config import EnergyWeights
from .targets import RecoveryTargets

CM = 100.0  #: metres → centimetres inside the energy
#: E_dis pulls a keypoint only while it is farther than this from the surface (m): a finger
#: touching with its side keeps its tip keypoint a radius away, and the contact term, not
#: E_dis, decides the last centimetre
KEYPOINT_MARGIN = 0.01


@dataclass
class EnergyTerms:
    """Each term per pose, (B,), plus the weighted total."""

    total: Tensor
    contact: Tensor
    direction: Tensor
    penetration: Tensor
    joint_limits: Tensor
    distance: Tensor

    def as_dict(self) -> dict[str, Tensor]:
        return {k: getattr(self, k) for k in ("total", "contact", "direction", "penetration", "joint_limits", "distance")}


def surface_keypoint_parts(hand: HandModel) -> Tensor:
    """(K,) part of each keypoint that lies on the hand's surface, −1 for the others.

    Keypoints inside the hand (joint centres of MANO, say) must not be pulled onto the
    object: only those within 3 mm of the collision surface at the open pose take part.
    """
    cached = getattr(hand, "_surface_keypoint_parts", None)
    if cached is not None:
        return cached
    with torch.no_grad():
        state = hand.forward(hand.make_pose(batch_size=1))
        on_surface = hand.signed_distance(state, state.keypoints)[0].abs() <= 0.003
    parts = torch.where(on_surface, hand.keypoint_parts, torch.full_like(hand.keypoint_parts, -1))
    hand._surface_keypoint_parts = parts
    return parts


class RecoveryEnergy:
    """Evaluates the energy of poses against fixed targets.

    ``object_sdf``: callable (B, M, 3) → (B, M) signed distance, negative inside.
    ``point_index``: (B, S) indices of the object points to evaluate each step.
    """

    def __init__(
        self,
        hand: HandModel,
        targets: RecoveryTargets,
        object_sdf,
        weights: EnergyWeights,
        point_index: Tensor,
        contact_threshold: float = 0.5,
    ):
        self.hand = hand
        self.sdf = object_sdf
        self._nearest: Tensor | None = None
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
        self.dir_weight = self.contact * reliable.to(self.contact.dtype)
        self._keypoint_targets(targets, in_contact & reliable)

    def _keypoint_targets(self, targets: RecoveryTargets, usable: Tensor) -> None:
        """Which keypoints the distance term pulls onto the object: (B, K) bool."""
        hand = self.hand
        kp_parts = surface_keypoint_parts(hand)
        if self.part is not None:
            allowed = (self.part[:, None, :] == kp_parts[None, :, None]) & usable[:, None, :]
        else:
            allowed = usable[:, None, :].expand(-1, len(kp_parts), -1)
        self.kp_allowed = allowed  # (B, K, S)
        self.kp_active = allowed.any(-1)  # (B, K)

    def __call__(self, pose: Tensor, refresh: bool = True) -> tuple[EnergyTerms, HandState]:
        """Energy of (B, 9 + D) poses.

        ``refresh=False`` reuses the nearest hand point of each object point found at the
        last refresh: the assignment moves slowly over a few steps, the exhaustive search
        is the costliest part of a step, and the gradient for a fixed assignment is exact.
        """
        hand, w = self.hand, self.w
        state = hand.forward(pose)
        hand_pts = state.surface_points
        if refresh or self._nearest is None or self._nearest.shape[0] != pose.shape[0]:
            self._nearest = nearest_hand_point(self.points, self.normals, hand_pts)
        dist, _ = aligned_distance(self.points, self.normals, hand_pts, nearest=self._nearest)
        c_bar = contact_from_distance(dist)
        e_cont = ((self.contact - c_bar) ** 2).sum(-1)

        if self.part is not None and self.direction is not None:
            centres = state.part_centres  # (B, J, 3)
            idx = self.part.clamp_min(0)
            c = torch.gather(centres, 1, idx[..., None].expand(-1, -1, 3))
            d_bar = torch.nn.functional.normalize(c - self.points, dim=-1)
            cos = (d_bar * self.direction).sum(-1)
            e_dir = (self.dir_weight * (1 - cos)).sum(-1)
        else:
            e_dir = torch.zeros_like(e_cont)

        sd_hand = self.sdf(state.surface_points)
        e_pen = torch.relu(-sd_hand).sum(-1) * CM

        lo, hi = hand.joint_limits
        q = pose[:, 9:]
        e_q = (torch.relu(q - hi) + torch.relu(lo - q)).pow(2).sum(-1)

        if self.kp_active.any():
            # (B, K) distance beyond the margin: a pull from afar, the contact term aligns
            d = (self.sdf(state.keypoints) - KEYPOINT_MARGIN).clamp_min(0)
            e_dis = torch.where(self.kp_active, d, torch.zeros_like(d)).sum(-1) * CM
        else:
            e_dis = torch.zeros_like(e_cont)

        total = w.contact * e_cont + w.direction * e_dir + w.hand * (
            w.penetration * e_pen + w.joint_limits * e_q + w.distance * e_dis
        )
        return EnergyTerms(total, e_cont, e_dir, e_pen, e_q, e_dis), state
