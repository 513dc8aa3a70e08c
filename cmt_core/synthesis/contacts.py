"""Where a hand may touch the object: contact candidates among its surface samples.

Candidates are the surface points on the **distal and middle** canonical parts (plus the
palm with ``contact_region="distal_middle_palm"``); on a finger of two phalanges (no middle
part: a Barrett finger, a two-link prosthetic finger) its proximal part stands in for the
middle, since it is the second-last phalanx there. Then the clearly dorsal ones are dropped: at the
open pose a candidate's outward normal must not point away from the grasp centre
g = palm.centre + r·palm.normal (r = half the hand's reach along the palm normal, at least
3 cm) by more than ``DORSAL_COS`` (the back of a finger cannot press an object the palm
faces). A hand whose candidates would be fewer than the number of contacts falls back to
every point of those parts; a hand with no such points at all raises
:class:`~cmt_core.synthesis.errors.SynthesisError`.

Shapes: C candidates, n contacts per grasp, B grasps.
"""

from __future__ import annotations

import torch
from torch import Tensor

from ..hands.model import HandModel
from ..parts import PART_FINGER, PART_IDS, PART_NAMES
from .errors import SynthesisError

DORSAL_COS = -0.3  #: cos of the largest angle between a candidate's normal and g − h
MIN_REACH = 0.03  #: m, least distance of the grasp centre from the palm


def contact_parts(region: str = "distal_middle", present=None) -> tuple[int, ...]:
    """Canonical part ids that may carry contacts; ``present`` (the hand's part ids): a finger
    with a proximal but no middle part contributes its proximal part."""
    ids = [i for i, n in enumerate(PART_NAMES) if n.endswith("_distal") or n.endswith("_middle")]
    if present is not None:
        have = {PART_NAMES[int(i)] for i in present}
        ids += [PART_IDS[n] for n in PART_NAMES if n.endswith("_proximal") and n in have
                and n.replace("_proximal", "_middle") not in have]
    if region == "distal_middle_palm":
        ids = [PART_IDS["palm"], *ids]
    elif region != "distal_middle":
        raise ValueError(f"unknown contact region {region!r}")
    return tuple(ids)


def contact_candidates(hand: HandModel, region: str = "distal_middle", minimum: int = 1) -> Tensor:
    """(C,) int64 indices into the hand's surface points that may be contacts."""
    allowed = torch.tensor(contact_parts(region, hand.parts_present), device=hand.device)
    on_part = (hand.surface_parts[:, None] == allowed[None]).any(-1)
    if not bool(on_part.any()):
        present = [PART_NAMES[i] for i in hand.parts_present]
        raise SynthesisError(
            f"hand {hand.name!r} has no surface points on distal or middle parts (it has {present}); "
            "synthesis needs fingertips to touch with. Label the finger links' parts in the hand "
            "plugin, or use contact_region='distal_middle_palm'."
        )
    with torch.no_grad():
        state = hand.forward(hand.make_pose(batch_size=1))
    root = state.root_transform[0]
    kw = dict(dtype=hand.dtype, device=hand.device)
    centre = root[:3, :3] @ torch.tensor(hand.palm.centre, **kw) + root[:3, 3]
    normal = root[:3, :3] @ torch.tensor(hand.palm.normal, **kw)
    pts, nrm = state.surface_points[0], state.surface_normals[0]
    reach = ((pts[on_part] - centre) @ normal).clamp_min(0).max()
    g = centre + normal * torch.clamp(0.5 * reach, min=MIN_REACH)
    to_g = torch.nn.functional.normalize(g - pts, dim=-1)
    facing = (nrm * to_g).sum(-1) > DORSAL_COS
    chosen = on_part & facing
    if int(chosen.sum()) < minimum:
        chosen = on_part
    return torch.nonzero(chosen).flatten()


def initial_contacts(hand: HandModel, candidates: Tensor, batch: int, n: int, generator: torch.Generator) -> Tensor:
    """(B, n) indices into ``candidates``, spread over the fingers.

    The first contact goes on the thumb when the hand has thumb candidates (the thumb opposes
    every other finger), the others on distinct other fingers in random order, then on
    further parts; within a finger the part (distal or middle) and the point are random.
    """
    parts = hand.surface_parts[candidates].cpu()
    fingers = [PART_FINGER.get(int(p), "palm") for p in parts]
    names = sorted(set(fingers))
    members = {f: torch.tensor([i for i, g in enumerate(fingers) if g == f]) for f in names}
    out = torch.empty(batch, n, dtype=torch.long)
    for b in range(batch):
        others = [names[i] for i in torch.randperm(len(names), generator=generator).tolist() if names[i] != "thumb"]
        order = (["thumb"] if "thumb" in members else []) + others
        for i in range(n):
            pool = members[order[i % len(order)]]
            out[b, i] = pool[torch.randint(len(pool), (1,), generator=generator)]
    return out.to(candidates.device)


def propose_switch(current: Tensor, num_candidates: int, probability: float, generator: torch.Generator) -> Tensor:
    """(B, n) proposal: each contact is re-drawn uniformly with ``probability``."""
    flip = torch.rand(current.shape, generator=generator) < probability
    fresh = torch.randint(num_candidates, current.shape, generator=generator)
    return torch.where(flip.to(current.device), fresh.to(current.device), current)
