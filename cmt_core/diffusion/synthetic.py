"""Synthetic map pairs with analytic maps, for smoke runs, benchmarks and learning checks.

Not grasps: each object is a random superquadric-like blob (metres), each task text names a
side of the object, and the maps follow from that side alone:

* contact: ``exp(-|x - g|^2 / (2 sigma^2))`` around the surface point ``g`` most extreme
  along the task's direction (sigma = 0.5 x the object's mean radius);
* part: the nearest of a few "finger" centres placed around ``g``, outside the surface
  (every point gets a part; ids are canonical ids in [0, 16));
* direction: unit vector from the point to the centre of its part.

A template and a target of the same task are two different random objects, so the model has
to move the contact region with the geometry and the text, which is what transfer needs.
"""

from __future__ import annotations

import math
from typing import Any

import torch

from ..maps.pairs import make_map_pair

#: task text -> unit direction of the grasped side
TASKS: dict[str, tuple[float, float, float]] = {
    "grasp it from the top": (0.0, 0.0, 1.0),
    "hold it by the side": (1.0, 0.0, 0.0),
    "lift it from below": (0.0, 0.0, -1.0),
    "pinch the front edge": (0.0, 1.0, 0.0),
}

#: canonical parts used for the synthetic "fingers": palm, index/middle/ring/thumb distal
_FINGER_PARTS = (0, 3, 6, 12, 15)


def synthetic_object(num_points: int, generator: torch.Generator) -> torch.Tensor:
    """(N, 3) points on a random smooth closed surface, metres, centred at the origin."""
    u = torch.randn(num_points, 3, generator=generator, dtype=torch.float64)
    u = u / u.norm(dim=-1, keepdim=True)
    axes = 0.03 + 0.05 * torch.rand(3, generator=generator, dtype=torch.float64)
    power = 0.6 + 0.8 * torch.rand(1, generator=generator, dtype=torch.float64)
    shaped = u.sign() * u.abs().pow(power)  # between rounded box and spiky blob
    shaped = shaped / shaped.norm(dim=-1, keepdim=True).clamp(min=1e-9) * u.norm(dim=-1, keepdim=True)
    pts = shaped * axes
    angle = float(torch.rand(1, generator=generator)) * 2 * math.pi
    c, s = math.cos(angle), math.sin(angle)
    rot = torch.tensor([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]], dtype=torch.float64)
    pts = pts @ rot.T
    return (pts - pts.mean(0)).to(torch.float32)


def synthetic_maps(points: torch.Tensor, task: str) -> dict[str, torch.Tensor]:
    """Analytic contact (N,), part (N,) and direction (N, 3) maps of ``points`` for ``task``."""
    if task not in TASKS:
        raise ValueError(f"unknown synthetic task {task!r}; known: {sorted(TASKS)}")
    axis = torch.tensor(TASKS[task], dtype=points.dtype)
    grasp = points[(points @ axis).argmax()]
    radius = points.norm(dim=-1).mean()
    sigma = 0.5 * radius
    contact = torch.exp(-(points - grasp).square().sum(-1) / (2 * sigma**2))
    # finger centres: around the grasp point, 2 cm outside along the axis
    helper = torch.tensor([0.0, 0.0, 1.0]) if abs(float(axis[2])) < 0.9 else torch.tensor([1.0, 0.0, 0.0])
    e1 = torch.linalg.cross(axis, helper)
    e1 = e1 / e1.norm()
    e2 = torch.linalg.cross(axis, e1)
    centres = [grasp + 0.02 * axis]
    for k in range(len(_FINGER_PARTS) - 1):
        a = 2 * math.pi * k / (len(_FINGER_PARTS) - 1)
        centres.append(grasp + 0.02 * axis + 0.8 * radius * (math.cos(a) * e1 + math.sin(a) * e2))
    centres_t = torch.stack(centres)  # (F, 3)
    nearest = torch.cdist(points, centres_t).argmin(-1)
    part = torch.tensor(_FINGER_PARTS)[nearest]
    direction = centres_t[nearest] - points
    direction = direction / direction.norm(dim=-1, keepdim=True).clamp(min=1e-9)
    return {"contact": contact, "part": part, "direction": direction}


def synthetic_map_pair(seed: int, num_points: int = 1024, task: str | None = None) -> dict[str, Any]:
    """One validated map pair (see :func:`cmt_core.maps.pairs.make_map_pair`)."""
    g = torch.Generator().manual_seed(int(seed))
    if task is None:
        names = sorted(TASKS)
        task = names[int(torch.randint(len(names), (1,), generator=g))]
    template = synthetic_object(num_points, g)
    target = synthetic_object(num_points, g)
    tm, am = synthetic_maps(template, task), synthetic_maps(target, task)
    return make_map_pair(
        template, tm["contact"], tm["part"], tm["direction"],
        target, am["contact"], am["part"], am["direction"],
        task_text=task, target_object=f"synthetic-{seed}",
    )
