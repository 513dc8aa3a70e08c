"""Ranking recovered candidates: features a simulator's verdict depends on, and one score.

Recovery optimises several candidates (restarts × map samples) per returned grasp; the
energy alone does not tell held grasps from dropped ones, so candidates are ranked by what
the lift test judges, measured on the candidate's final pose (object frame, metres):

- ``penetration_mm``: the deeper of the hand inside the object (the object's signed
  distance at the hand's surface points) and the object inside the hand (the hand's own
  signed distance at the object's points), as the simulator's penetration gate reads it;
- ``contact_parts``: canonical parts with a point within 2 mm of the surface;
- ``near_parts``: parts within the squeeze's reach (5 mm), which the squeeze presses on;
- ``closure``: the distance from the origin of the convex hull of the contact wrenches,
  each part within reach contributing the edges of its friction cone (unit forces, torques
  about the object's centre in units of its radius): 0 when the contacts can balance any
  push, up to 1 when they all push one way (:func:`wrench_hull_distance`);

and, read by selection models (:mod:`.selection_model`) rather than the fixed rules:

- ``hand_in_object_mm`` and ``object_in_hand_mm``: the two penetrations apart;
- ``thumb_gap_mm`` and ``palm_gap_mm``: the signed distance to the surface of the closest
  thumb part and of the palm, clipped to [−GAP_CLIP_MM, GAP_CLIP_MM] (a hand without the part
  reads the upper bound);
- ``fingers_near``: fingers (thumb included) with a part within reach;
- ``touching``: the share of the hand's surface points within 2 mm of the surface;
- ``contact_offset``: the distance of the centroid of the parts within reach from the
  object's centre, in units of its radius (2 with none within reach).

:func:`selection_score` combines them into one number per candidate, lower is better
(:func:`cmt_core.transfer.selection.select_candidates` keeps the best of each grasp's).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor

from ..metrics import CONTACT_PART_THRESHOLD, MAX_PENETRATION_MM, object_in_hand_depth
from ..parts import NUM_PARTS, PART_FINGER, PART_IDS
from . import selection_model

FINGERS = ("thumb", "index", "middle", "ring", "little")  #: the fingers ``fingers_near`` counts

#: parts within this of the surface contribute to the closure measure (the squeeze's reach, m)
REACH = 0.005
FRICTION = 0.6  #: friction coefficient of the cone edges (the default physics' value)
CONE_EDGES = 4  #: edges per friction cone
HULL_ITERATIONS = 64  #: Frank-Wolfe iterations of the hull distance

SCORE_RULES = ("physics", "learned", "energy")
GATE_SPARE_MM = 1.0  #: mm below the penetration gate a candidate must stay to rank first
GATE_PENALTY = 1e6  #: added to the score of a candidate beyond it
GAP_CLIP_MM = 20.0  #: the thumb and palm gaps are clipped to ± this

#: the features the fixed rules read; the rest are optional (None where not computed)
CORE_FEATURES = ("penetration_mm", "contact_parts", "near_parts", "closure")
EXTRA_FEATURES = ("hand_in_object_mm", "object_in_hand_mm", "thumb_gap_mm", "palm_gap_mm", "fingers_near",
                  "touching", "contact_offset")


@dataclass
class CandidateFeatures:
    """Per-candidate features, each (B,) (see the module docstring)."""

    penetration_mm: Tensor
    contact_parts: Tensor
    near_parts: Tensor
    closure: Tensor
    hand_in_object_mm: Tensor | None = None
    object_in_hand_mm: Tensor | None = None
    thumb_gap_mm: Tensor | None = None
    palm_gap_mm: Tensor | None = None
    fingers_near: Tensor | None = None
    touching: Tensor | None = None
    contact_offset: Tensor | None = None

    def as_dict(self) -> dict[str, Tensor]:
        """The features that are set, by name."""
        return {k: getattr(self, k) for k in CORE_FEATURES + EXTRA_FEATURES if getattr(self, k) is not None}

    @classmethod
    def from_arrays(cls, table) -> "CandidateFeatures":
        """The features found in ``table``, a mapping of name to (B,) arrays (a labelled
        candidates file); other entries (energy, rates, poses) are left out."""
        return cls(**{k: torch.as_tensor(table[k]) for k in CORE_FEATURES + EXTRA_FEATURES if k in table})

    @classmethod
    def cat(cls, parts: list["CandidateFeatures"]) -> "CandidateFeatures":
        """The features of several batches, one after another (a feature set in every part)."""
        names = [k for k in CORE_FEATURES + EXTRA_FEATURES if all(getattr(f, k) is not None for f in parts)]
        return cls(**{k: torch.cat([getattr(f, k) for f in parts]) for k in names})


def wrench_hull_distance(wrenches: Tensor, mask: Tensor, iterations: int = HULL_ITERATIONS) -> Tensor:
    """(B,) distance from the origin to the convex hull of masked wrenches (B, W, 6).

    Frank-Wolfe with exact line search on the simplex of the masked wrenches; rows with no
    wrench read 1 + the largest possible value (no closure at all)."""
    b, w, _ = wrenches.shape
    m = mask.to(wrenches.dtype)
    count = m.sum(-1, keepdim=True)
    alpha = m / count.clamp_min(1)
    for _ in range(iterations):
        x = (alpha[..., None] * wrenches).sum(1)  # (B, 6)
        grad = (wrenches * x[:, None]).sum(-1)  # (B, W): ⟨w_k, x⟩
        grad = torch.where(mask, grad, torch.full_like(grad, math.inf))
        k = grad.argmin(-1)
        s = wrenches[torch.arange(b), k]  # (B, 6) the hull vertex of least ⟨·, x⟩
        d = s - x
        step = (-(x * d).sum(-1) / (d * d).sum(-1).clamp_min(1e-12)).clamp(0, 1)
        alpha = alpha * (1 - step[:, None])
        alpha[torch.arange(b), k] += step
    x = (alpha[..., None] * wrenches).sum(1)
    dist = x.norm(dim=-1)
    return torch.where(count[:, 0] > 0, dist, torch.full_like(dist, 2.0))


def _cone_edges(normal: Tensor, friction: float, edges: int) -> Tensor:
    """(…, 3) inward unit normals → (…, E, 3) unit edge directions of their friction cones."""
    n = torch.nn.functional.normalize(normal, dim=-1)
    helper = torch.where(n[..., :1].abs() < 0.9, torch.tensor([1.0, 0, 0], dtype=n.dtype, device=n.device),
                         torch.tensor([0, 1.0, 0], dtype=n.dtype, device=n.device))
    t1 = torch.nn.functional.normalize(torch.cross(n, helper.expand_as(n), dim=-1), dim=-1)
    t2 = torch.cross(n, t1, dim=-1)
    angles = torch.arange(edges, dtype=n.dtype, device=n.device) * (2 * math.pi / edges)
    tang = torch.cos(angles)[:, None] * t1[..., None, :] + torch.sin(angles)[:, None] * t2[..., None, :]
    return torch.nn.functional.normalize(n[..., None, :] + friction * tang, dim=-1)


def candidate_features(hand, poses: Tensor, points: Tensor, normals: Tensor, object_sdf, *,
                       friction: float = FRICTION, chunk: int = 64) -> CandidateFeatures:
    """Features of (B, 9 + D) poses of ``hand`` on an object given by its points (N, 3),
    outward normals (N, 3) and signed distance (callable (B, P, 3) → (B, P))."""
    out: list[CandidateFeatures] = []
    pts = points.to(hand.device, hand.dtype)
    nrm = torch.nn.functional.normalize(normals.to(hand.device, hand.dtype), dim=-1)
    centre = pts.mean(0)
    radius = float((pts - centre).norm(dim=-1).max().clamp_min(1e-3))
    parts = hand.surface_parts.to(hand.device).long()
    thumb = torch.tensor([PART_IDS[f"thumb_{k}"] for k in ("proximal", "middle", "distal")], device=hand.device)
    finger_of = torch.tensor([FINGERS.index(PART_FINGER[j]) if j in PART_FINGER else -1 for j in range(NUM_PARTS)],
                             device=hand.device)
    with torch.no_grad():
        for rows in poses.split(chunk):
            state = hand.forward(rows.to(hand.device, hand.dtype))
            b = rows.shape[0]
            sd = object_sdf(state.surface_points)  # (b, P)
            in_object = torch.relu(-sd).amax(-1)
            in_hand = object_in_hand_depth(hand, state, pts)
            index = parts[None].expand(b, -1)
            gap = sd.new_full((b, NUM_PARTS), math.inf).scatter_reduce(1, index, sd, "amin", include_self=True)
            # the closest point of each part and the object's normal nearest to it
            at_min = torch.where(sd == gap.gather(1, index), 0.0, math.inf) + torch.arange(
                sd.shape[1], device=sd.device, dtype=sd.dtype)[None]
            first = torch.full((b, NUM_PARTS), math.inf, dtype=sd.dtype, device=sd.device).scatter_reduce(
                1, index, at_min, "amin", include_self=True)
            has = torch.isfinite(first)
            which = torch.where(has, first, 0.0).long()  # (b, J) index of each part's closest point
            x = torch.gather(state.surface_points, 1, which[..., None].expand(-1, -1, 3))  # (b, J, 3)
            nearest = torch.cdist(x, pts[None].expand(b, -1, -1)).argmin(-1)  # (b, J)
            inward = -nrm[nearest]  # (b, J, 3)
            edges = _cone_edges(inward, friction, CONE_EDGES)  # (b, J, E, 3)
            r = ((x - centre) / radius)[..., None, :].expand_as(edges)
            wrench = torch.cat([edges, torch.cross(r, edges, dim=-1)], dim=-1).reshape(b, -1, 6)
            reach = (has & (gap <= REACH))
            closure = wrench_hull_distance(wrench, reach[..., None].expand(-1, -1, CONE_EDGES).reshape(b, -1))
            gap_mm = torch.where(has, gap * 1000.0, GAP_CLIP_MM).clamp(-GAP_CLIP_MM, GAP_CLIP_MM)
            fingers = torch.zeros(b, len(FINGERS), dtype=torch.long, device=sd.device)
            fingers.scatter_reduce_(1, finger_of[finger_of >= 0][None].expand(b, -1), reach[:, finger_of >= 0].long(),
                                    "amax")
            w = reach.to(x.dtype)[..., None]
            centroid = (x * w).sum(1) / w.sum(1).clamp_min(1.0)
            offset = torch.where(reach.any(-1), (centroid - centre).norm(dim=-1) / radius, 2.0)
            out.append(CandidateFeatures(
                penetration_mm=torch.maximum(in_object, in_hand) * 1000.0,
                contact_parts=(has & (gap <= CONTACT_PART_THRESHOLD)).sum(-1),
                near_parts=reach.sum(-1),
                closure=closure,
                hand_in_object_mm=in_object * 1000.0,
                object_in_hand_mm=in_hand * 1000.0,
                thumb_gap_mm=gap_mm[:, thumb].amin(-1),
                palm_gap_mm=gap_mm[:, PART_IDS["palm"]],
                fingers_near=(fingers > 0).sum(-1),
                touching=(sd <= CONTACT_PART_THRESHOLD).to(sd.dtype).mean(-1),
                contact_offset=offset,
            ))
    return CandidateFeatures.cat(out)


def _learned_model(rule: str, hand: str | None):
    """``hand``'s selection model when ``rule`` is ``"learned"`` and it has one, else None."""
    if rule != "learned" or hand is None:
        return None
    return selection_model.shipped_selection_model(hand)


def resolved_rule(rule: str, hand: str | None) -> str:
    """The rule :func:`selection_score` applies: ``"learned"`` falls back to ``"physics"``
    for a hand without a selection model (:mod:`cmt_core.recovery.selection_model`)."""
    if rule == "learned":
        return "learned" if _learned_model(rule, hand) is not None else "physics"
    return rule


def selection_score(features: CandidateFeatures, energy: Tensor | None = None, rule: str = "physics",
                    max_penetration_mm: float = MAX_PENETRATION_MM, hand: str | None = None,
                    model: "selection_model.SelectionModel | None" = None) -> Tensor:
    """(B,) score of each candidate, lower is better.

    ``"physics"``: candidates that pass the simulator's penetration gate (with a millimetre
    to spare) first, then by the recovery energy; ``"learned"``: the gate first, then by the
    log-odds of holding of ``hand``'s selection model (the ``physics`` rule for a hand
    without one, see :func:`resolved_rule`), or of ``model`` where one is given (a model
    being evaluated); ``"energy"``: the energy alone."""
    if rule not in SCORE_RULES:
        raise ValueError(f"unknown selection rule {rule!r}; choose one of {', '.join(SCORE_RULES)}")
    if energy is None:
        raise ValueError(f"the {rule!r} selection rule needs the candidates' energies")
    if rule == "energy":
        return energy.to(features.closure)
    pen = features.penetration_mm.to(energy.dtype)
    over = (pen > max_penetration_mm - GATE_SPARE_MM).to(energy.dtype)
    if rule != "learned":
        model = None
    elif model is None:
        model = _learned_model(rule, hand)
    if model is not None:
        return GATE_PENALTY * over - model.logit(features, energy).to(energy.device, energy.dtype)
    return GATE_PENALTY * over + energy


__all__ = ["CORE_FEATURES", "EXTRA_FEATURES", "CandidateFeatures", "candidate_features", "resolved_rule",
           "selection_score", "wrench_hull_distance", "SCORE_RULES"]
