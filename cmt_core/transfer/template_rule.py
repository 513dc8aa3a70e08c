"""The rule a shipped template grasp obeys: it holds, the thumb opposes, several parts touch.

A template is what every transfer copies, so a weak one (a grasp that barely passes a
simulator, or pinches with one finger) caps every transfer made from it. A template grasp
is accepted when, on its own object:

- it holds in the SAPIEN lift test in at least :data:`MIN_TRIAL_RATE` of
  :data:`TRIALS` randomly rotated trials;
- the hand's opposing part touches: a thumb part (or, for a hand without a thumb, any part
  the hand's description lists as opposing) within 2 mm of the surface;
- at least :data:`MIN_PARTS` canonical parts are within 2 mm of the surface.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from ..metrics import CONTACT_PART_THRESHOLD
from ..parts import NUM_PARTS

MIN_TRIAL_RATE = 0.8  #: share of lift trials a template grasp must hold
TRIALS = 10  #: lift trials of the rule
MIN_PARTS = 3  #: canonical parts within 2 mm of the surface
THUMB_PARTS = (13, 14, 15)  #: canonical thumb parts (proximal, middle, distal)


@dataclass
class TemplateVerdict:
    """The rule's reading of one grasp."""

    trial_rate: float | None  #: share of lift trials held (None: not simulated)
    contact_parts: int
    thumb_contact: bool

    @property
    def ok(self) -> bool:
        return (self.trial_rate is not None and self.trial_rate >= MIN_TRIAL_RATE and self.thumb_contact
                and self.contact_parts >= MIN_PARTS)

    def to_dict(self) -> dict:
        return {"trial_rate": self.trial_rate, "contact_parts": self.contact_parts,
                "thumb_contact": self.thumb_contact, "ok": self.ok}


def contact_of(hand, poses: torch.Tensor, object_sdf) -> tuple[list[int], list[bool]]:
    """Per grasp: canonical parts within 2 mm of the surface, and whether a thumb part is."""
    with torch.no_grad():
        state = hand.forward(poses.to(hand.device, hand.dtype))
        sd = object_sdf(state.surface_points)  # (B, P)
        parts = hand.surface_parts.to(sd.device).long()
        near = (sd <= CONTACT_PART_THRESHOLD).to(sd.dtype)
        counts = torch.zeros(sd.shape[0], NUM_PARTS, dtype=sd.dtype, device=sd.device).index_add_(1, parts, near)
        touching = counts > 0
    thumb = touching[:, list(THUMB_PARTS)].any(-1)
    return touching.sum(-1).tolist(), thumb.tolist()


def template_verdicts(hand, poses: torch.Tensor, cloud, simulator=None, *, seed: int = 0,
                      trial_rates: list[float] | None = None) -> list[TemplateVerdict]:
    """The rule for (B, 9 + D) poses of ``hand`` on ``cloud`` (an ObjectCloud with its mesh).

    The lift trial rates come from ``simulator`` (a loaded SAPIEN simulator) or, to check a
    file's recorded verdicts, from ``trial_rates``."""
    parts, thumb = contact_of(hand, poses, cloud.sdf("grid", resolution=96))
    if trial_rates is None and simulator is not None:
        results = simulator.evaluate(hand, poses.detach().cpu(), cloud.mesh, protocol="lift", seed=seed, trials=TRIALS)
        trial_rates = [float(r.success_rate) for r in results]
    rates = trial_rates or [None] * len(parts)
    return [TemplateVerdict(rate, int(p), bool(t)) for rate, p, t in zip(rates, parts, thumb)]


__all__ = ["TemplateVerdict", "template_verdicts", "contact_of", "MIN_TRIAL_RATE", "MIN_PARTS", "TRIALS"]
