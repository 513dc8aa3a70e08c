"""The recovery energy (paper Eq. L_syn and A.2), for any :class:`HandModel`.

E = λ_cont·E_cont + λ_dir·E_dir + λ_h·(λ_pen·E_pen + λ_q·E_q + λ_dis·E_dis)

- E_cont = Σ_i (ĉ_i − c̄_i(q))² over the object points in use (sum, not mean, so that a
  few hundred contact points weigh against the hand terms).
- E_dir = Σ_i w_i (1 − cos(d̂_i, d̄_i(q))), with d̄_i the unit vector from o_i to the
  current centre of part p̂_i, and w_i = ĉ_i on reliable points (0 elsewhere).
- E_pen = Σ_h ReLU(−ς(h)) over hand surface points, ς the object's signed distance, in cm.
- E_q = ‖ReLU(θ − θ_upper) + ReLU(θ_lower − θ)‖².
- E_dis = Σ_k dist(h_k, target_k) in cm, for the keypoints on parts the maps put in
  contact: target_k is the nearest reliable object point labelled with the keypoint's
  part (the nearest contact point when there is no part map).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from ..hands.model import HandModel, HandState
from ..maps.contact import contact_map
from .config import EnergyWeights
from .targets import RecoveryTargets

CM = 100.0  #: metres → centimetres inside the energy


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
        """Per keypoint: which object points it may be pulled to (B, K, S) mask."""
        hand = self.hand
        kp_parts = hand.keypoint_parts
        if self.part is not None:
            allowed = (self.part[:, None, :] == kp_parts[None, :, None]) & usable[:, None, :]
        else:
            allowed = usable[:, None, :].expand(-1, len(kp_parts), -1)
        self.kp_allowed = allowed  # (B, K, S)
        self.kp_active = allowed.any(-1)  # (B, K)

    def __call__(self, pose: Tensor) -> tuple[EnergyTerms, HandState]:
        hand, w = self.hand, self.w
        state = hand.forward(pose)
        c_bar = contact_map(self.points, self.normals, state.surface_points)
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
            d = torch.cdist(state.keypoints, self.points)  # (B, K, S)
            d = d.masked_fill(~self.kp_allowed, float("inf")).min(-1).values
            e_dis = torch.where(self.kp_active, d, torch.zeros_like(d)).sum(-1) * CM
        else:
            e_dis = torch.zeros_like(e_cont)

        total = w.contact * e_cont + w.direction * e_dir + w.hand * (
            w.penetration * e_pen + w.joint_limits * e_q + w.distance * e_dis
        )
        return EnergyTerms(total, e_cont, e_dir, e_pen, e_q, e_dis), state
