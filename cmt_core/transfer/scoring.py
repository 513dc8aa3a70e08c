"""Per-grasp figures and the ``ok`` verdict of recovered grasps, one way for every caller.

:func:`score_grasps` is what ``cmt transfer`` (the pipeline), ``cmt recover`` and the
benchmark methods write beside each grasp: penetration both ways, contact coverage, the
canonical parts touching the object, the contact error against the maps the grasp was
recovered from and those maps' contact mass, and ``ok`` under the configured thresholds
(:func:`~cmt_core.metrics.grasp_ok`); :func:`add_simulation` folds a simulator's verdicts in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import torch
from torch import Tensor

from ..metrics import MAX_PENETRATION_MM, MIN_CONTACT_PARTS, evaluate_grasps, grasp_ok


@dataclass(frozen=True)
class Thresholds:
    """When a grasp is ``ok`` (:func:`~cmt_core.metrics.grasp_ok`)."""

    #: recovered grasps penetrating deeper than this (mm) are not ok
    max_penetration_mm: float = MAX_PENETRATION_MM
    #: without a simulator, ``ok`` also needs this many canonical parts within 2 mm
    min_contact_parts: int = MIN_CONTACT_PARTS

    def ok(self, row: dict, sim_success: bool | None = None) -> bool:
        return grasp_ok(row.get("max_penetration_mm", math.inf), row.get("contact_parts"), sim_success,
                        max_penetration_mm=self.max_penetration_mm, min_contact_parts=self.min_contact_parts)


def score_grasps(
    hand,
    poses: Tensor,
    points: Tensor,
    normals: Tensor,
    sdf,
    reference_contact: Tensor | None = None,
    *,
    info: Sequence[dict] | None = None,
    thresholds: Thresholds = Thresholds(),
) -> list[dict]:
    """One metrics dict per grasp of ``poses`` (B, 9 + D) on the object's ``points`` and
    ``normals`` (N, 3) and signed distance ``sdf``.

    ``reference_contact`` (B, N): the contact maps the grasps were recovered from; with it,
    each row has the contact error of the grasp's own contact map against it and its mean
    (``contact_mass``: 0 for a map that touches nothing, whose error is then small for a hand
    that touches nothing either). ``info``: per-grasp entries written into the rows first
    (how each candidate was chosen). ``ok`` comes last, by ``thresholds``.
    """
    from ..maps import maps_from_hand

    with torch.no_grad():
        state = hand.forward(poses)
        contact = ref = None
        if reference_contact is not None:
            contact = maps_from_hand(hand, state, points, normals).contact
            ref = reference_contact.to(contact)
        rows = evaluate_grasps(hand, state, points, sdf, contact=contact, reference_contact=ref).to_dicts()
    mass = None if reference_contact is None else reference_contact.float().mean(1).cpu()
    for i, row in enumerate(rows):
        if info is not None:
            row.update(info[i])
        if mass is not None:
            row["contact_mass"] = float(mass[i])
        row["ok"] = thresholds.ok(row)
    return rows


def add_simulation(rows: list[dict], results, thresholds: Thresholds = Thresholds()) -> list[dict]:
    """A simulator's verdicts in the rows: ``sim_success``, ``sim_trial_rate`` and ``ok``
    from the penetration and the simulator's success."""
    for row, r in zip(rows, results):
        row["sim_success"] = bool(r.success)
        row["sim_trial_rate"] = float(r.success_rate)
        row["ok"] = thresholds.ok(row, row["sim_success"])
    return rows
