"""A picture of a hand alone at its open pose (``cmt hands show NAME --picture FILE.png``).

Two orthographic views in the palm frame (facing the palm, and from the side), surface
points coloured by canonical part, keypoints marked and named, the palm frame drawn as
arrows (normal red, finger blue). Root frame, metres; matplotlib with the Agg backend.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from ..parts import PART_NAMES
from .colours import PART_COLOURS
from .pictures import draw_part_key, new_figure, save_figure


def open_pose_geometry(hand) -> dict:
    """Surface points (P, 3), parts (P,), keypoints (K, 3) and, for linked hands, link origins
    (L, 3) at the open pose in the root frame (metres)."""
    with torch.no_grad():
        state = hand.forward(hand.make_pose(batch_size=1))
    out = {
        "points": state.surface_points[0].double().cpu().numpy(),
        "parts": hand.surface_parts.cpu().numpy(),
        "keypoints": state.keypoints[0].double().cpu().numpy(),
    }
    if state.link_transforms is not None and hasattr(hand, "link_names"):
        out["links"] = state.link_transforms[0, :, :3, 3].double().cpu().numpy()
    return out


def save_hand_picture(hand, path: str | Path) -> Path:
    """Write the open-pose picture of ``hand`` (a :class:`HandModel`) to ``path`` (PNG)."""
    geo = open_pose_geometry(hand)
    centre = np.asarray(hand.palm.centre, dtype=np.float64)
    normal = np.asarray(hand.palm.normal, dtype=np.float64)
    finger = np.asarray(hand.palm.finger, dtype=np.float64)
    lateral = np.cross(finger, normal)
    views = [("facing the palm", lateral, finger, normal), ("from the side", normal, finger, -lateral)]
    fig = new_figure(8.0, 4.6)
    grid = fig.add_gridspec(2, 2, height_ratios=[6, 1], left=0.04, right=0.98, top=0.9, bottom=0.02, wspace=0.08)
    fig.suptitle(f"{hand.name}: open pose, parts coloured; keypoints black; palm normal red, finger blue", fontsize=8)
    pts, kps = geo["points"], geo["keypoints"]
    span = float(np.ptp(pts, axis=0).max()) or 0.1
    for col, (title, u, v, depth) in enumerate(views):
        ax = fig.add_subplot(grid[0, col])
        order = np.argsort(pts @ depth)  # far points first, near points on top
        ax.scatter(pts[order] @ u, pts[order] @ v, s=4, c=PART_COLOURS[geo["parts"][order]], linewidths=0)
        ax.scatter(kps @ u, kps @ v, s=14, marker="x", c="black", linewidths=0.8)
        for name, k in zip(hand.keypoint_names, kps):
            ax.annotate(name, (k @ u, k @ v), fontsize=4.5, xytext=(2, 2), textcoords="offset points")
        for vec, colour in ((normal, "red"), (finger, "blue")):
            ax.annotate("", xy=((centre + 0.3 * span * vec) @ u, (centre + 0.3 * span * vec) @ v),
                        xytext=(centre @ u, centre @ v), arrowprops=dict(arrowstyle="->", color=colour, lw=1.2))
        ax.plot([centre @ u], [centre @ v], marker="o", ms=3, color="black")
        ax.set_aspect("equal")
        ax.set_title(title, fontsize=7)
        ax.tick_params(labelsize=5)
    draw_part_key(fig.add_subplot(grid[1, :]), hand.parts_present)
    return save_figure(fig, path)


def position_rows(hand) -> list[dict]:
    """Rows ``{kind, name, x, y, z}`` of link origins and keypoints at the open pose (m)."""
    geo = open_pose_geometry(hand)
    rows = []
    for name, p in zip(getattr(hand, "link_names", []), geo.get("links", [])):
        rows.append({"kind": "link", "name": name, "xyz": [float(x) for x in p]})
    for name, p, part in zip(hand.keypoint_names, geo["keypoints"], hand.keypoint_parts.tolist()):
        rows.append({"kind": "keypoint", "name": name, "xyz": [float(x) for x in p],
                     "part": PART_NAMES[part] if part >= 0 else None})
    return rows


__all__ = ["open_pose_geometry", "position_rows", "save_hand_picture"]
