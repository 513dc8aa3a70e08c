"""PNG pictures of maps, transfers and grasps (matplotlib, Agg, no display, no GPU).

Everything is in the object frame, in metres. Points are drawn as depth-sorted discs seen by
an orthographic :class:`~cmt_core.viz.camera.Camera` (z up), so every panel of one figure
shares one view. No pyplot: figures are :class:`matplotlib.figure.Figure` objects saved
with the Agg canvas, so importing this module never changes a user's backend.

Shape letters as in :mod:`cmt_core.hands.model`: N object points, P hand surface points,
D joints, J = 16 canonical parts.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Union

import numpy as np

from ..parts import PART_NAMES
from .camera import Camera, frame, marker_area
from .colours import (
    CONTACT_CMAP,
    CONTACT_SHOWN,
    OBJECT_GREY,
    PART_COLOURS,
    contact_colours,
    direction_colours,
    fade,
    part_colours,
)

PANEL_INCHES = 3.0  #: width (and height) of one picture panel
KEY_INCHES = 1.0  #: height of the key strip (colour bar / legend) under a panel row
DPI = 110
MAX_ARROWS = 48  #: direction arrows drawn per panel, on the most touched points
ARROW_FRACTION = 0.16  #: arrow length as a fraction of the window width
MAP_VIEW = "iso"  #: default view of map pictures

ViewLike = Union[str, tuple[float, float], Camera]  #: a view name, (elev, azim) or a camera


# ----------------------------------------------------------------------------- inputs
def _array(x, name: str, shape_tail: tuple[int, ...], n: int | None = None, dtype=np.float64) -> np.ndarray:
    """A numpy copy of ``x`` (tensor or array) with checked trailing shape and length."""
    if hasattr(x, "detach"):
        x = x.detach().cpu().numpy()
    a = np.asarray(x, dtype=dtype)
    if a.ndim != 1 + len(shape_tail) or tuple(a.shape[1:]) != shape_tail:
        want = "(N" + "".join(f", {s}" for s in shape_tail) + ")"
        raise ValueError(f"{name} must have shape {want}, got {tuple(a.shape)}")
    if n is not None and a.shape[0] != n:
        raise ValueError(f"{name} has {a.shape[0]} rows but there are {n} points")
    if a.dtype.kind == "f" and not np.isfinite(a).all():
        raise ValueError(f"{name} contains NaN or infinity")
    return a


@dataclass
class _Layer:
    """Points to draw with their colours; ``size`` is the marker area (points²) or None."""

    points: np.ndarray  # (M, 3)
    colours: np.ndarray  # (M, 3)
    normals: np.ndarray | None = None  # (M, 3)
    size: float | None = None
    shaded: bool = True


def _cull(layer: _Layer, camera: Camera) -> _Layer:
    """The layer without its back-facing points (when it has normals)."""
    if layer.normals is None:
        return layer
    keep = camera.facing(layer.normals)
    if keep.all() or not keep.any():
        return layer
    return _Layer(layer.points[keep], layer.colours[keep], layer.normals[keep], layer.size, layer.shaded)


# ----------------------------------------------------------------------------- figures
def new_figure(width: float, height: float):
    """A matplotlib figure of ``width`` × ``height`` inches at the pictures' resolution (no pyplot state)."""
    from matplotlib.figure import Figure

    return Figure(figsize=(width, height), dpi=DPI)


def save_figure(fig, path: str | os.PathLike) -> Path:
    """Write ``fig`` as a PNG on white to ``path`` (its folder made if missing); returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI, facecolor="white")
    return path


def _axes_inches(fig, ax) -> float:
    return ax.get_position().width * fig.get_figwidth()


def _draw_points(fig, ax, layers: Sequence[_Layer], camera: Camera, window=None):
    """Draw the layers far-to-near on a 2-D axes; returns the (cx, cy, half) window used."""
    layers = [_cull(layer, camera) for layer in layers]
    screens = [camera.project(layer.points) for layer in layers]
    if window is None:
        window = frame(np.concatenate([s for s, _ in screens]))
    cx, cy, half = window
    inches = _axes_inches(fig, ax)
    xy, depth, rgb, size = [], [], [], []
    for layer, (s, d) in zip(layers, screens):
        if not len(s):
            continue
        shade = camera.shade(layer.normals, d) if layer.shaded else np.ones(len(d))
        xy.append(s)
        depth.append(d)
        rgb.append(np.clip(layer.colours * shade[:, None], 0, 1))
        area = layer.size if layer.size is not None else marker_area(layer.points, half, inches)
        size.append(np.full(len(s), area))
    ax.set_xlim(cx - half, cx + half)
    ax.set_ylim(cy - half, cy + half)
    ax.set_aspect("equal")
    ax.set_axis_off()
    if xy:
        xy, depth, rgb, size = (np.concatenate(v) for v in (xy, depth, rgb, size))
        order = np.argsort(depth, kind="stable")
        ax.scatter(xy[order, 0], xy[order, 1], c=rgb[order], s=size[order], marker="o",
                   linewidths=0, edgecolors="none", rasterized=True)
    return window


def _scale_bar(ax, window) -> None:
    """A metric scale bar (about a quarter of the window) in the lower left corner."""
    cx, cy, half = window
    target = half / 2
    steps = np.array([0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0])
    length = float(steps[steps <= target].max()) if (steps <= target).any() else float(steps[0])
    x0, y0 = cx - half * 0.92, cy - half * 0.94
    ax.plot([x0, x0 + length], [y0, y0], color="k", lw=1.5, solid_capstyle="butt")
    label = f"{length * 100:g} cm" if length >= 0.01 else f"{length * 1000:g} mm"
    ax.text(x0 + length / 2, y0 + half * 0.03, label, ha="center", va="bottom", fontsize=6)


def _no_map(ax, what: str) -> None:
    ax.set_axis_off()
    ax.text(0.5, 0.5, f"no {what} map", ha="center", va="center", fontsize=8, color="0.4",
            transform=ax.transAxes)


def _contact_key(fig, ax, label: str = "contact") -> None:
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize

    ax.set_axis_off()
    cax = ax.inset_axes([0.1, 0.55, 0.8, 0.16])
    bar = fig.colorbar(ScalarMappable(Normalize(0, 1), CONTACT_CMAP), cax=cax, orientation="horizontal")
    bar.ax.tick_params(labelsize=6, length=2)
    bar.set_label(label, fontsize=7, labelpad=1)


def draw_part_key(ax, parts: Sequence[int], note: str | None = None) -> None:
    """A legend of the canonical ``parts`` in their colours on axes ``ax`` (``note`` below it)."""
    from matplotlib.lines import Line2D

    ax.set_axis_off()
    handles = [Line2D([], [], ls="", marker="o", ms=5, mec="none", mfc=PART_COLOURS[p],
                      label=PART_NAMES[p].replace("_", " ")) for p in parts]
    if handles:
        ax.legend(handles=handles, loc="upper center", ncol=3 if len(handles) <= 9 else 4, fontsize=5.5, frameon=False,
                  handletextpad=0.1, columnspacing=0.6, labelspacing=0.2, borderaxespad=0.0)
    if note or not handles:
        ax.text(0.5, 0.3 if handles else 0.5, note or "no touched part", ha="center", va="bottom",
                fontsize=6, color="0.35", transform=ax.transAxes)


def _direction_key(ax) -> None:
    from matplotlib.lines import Line2D

    ax.set_axis_off()
    axes = {"+x": (1, 0, 0), "+y": (0, 1, 0), "+z": (0, 0, 1), "−x": (-1, 0, 0), "−y": (0, -1, 0), "−z": (0, 0, -1)}
    handles = [Line2D([], [], ls="", marker="s", ms=5, mec="none",
                      mfc=direction_colours(np.array([v]))[0], label=k) for k, v in axes.items()]
    ax.legend(handles=handles, loc="upper center", ncol=3, fontsize=6, frameon=False,
              handletextpad=0.1, columnspacing=0.8, labelspacing=0.2, borderaxespad=0.0)
    ax.text(0.5, 0.3, "colour (d+1)/2; arrows towards the part centre", ha="center", va="bottom",
            fontsize=5.5, color="0.35", transform=ax.transAxes)


def _touched_parts(part: np.ndarray, contact: np.ndarray) -> list[int]:
    touched = contact >= CONTACT_SHOWN / 2
    return sorted({int(p) for p in np.unique(part[touched])})


def _arrows(ax, camera: Camera, points, direction, contact, window) -> None:
    """Short arrows along the direction map on up to :data:`MAX_ARROWS` touched points."""
    idx = np.flatnonzero(contact >= CONTACT_SHOWN)
    if not len(idx):
        return
    if len(idx) > MAX_ARROWS:
        idx = np.random.default_rng(0).choice(idx, MAX_ARROWS, replace=False)
    start, depth = camera.project(points[idx])
    d = direction[idx] / np.maximum(np.linalg.norm(direction[idx], axis=1, keepdims=True), 1e-9)
    uv = camera.project_vectors(d) * (2 * window[2] * ARROW_FRACTION)
    ax.quiver(start[:, 0], start[:, 1], uv[:, 0], uv[:, 1], angles="xy", scale_units="xy", scale=1,
              color="0.1", width=0.004, headwidth=3.5, headlength=4, zorder=3)


def _check_maps(points, contact, part, direction) -> tuple:
    points = _array(points, "points", (3,))
    n = len(points)
    if n == 0:
        raise ValueError("points is empty")
    contact = _array(contact, "contact", (), n)
    part = None if part is None else _array(part, "part", (), n, dtype=np.int64)
    direction = None if direction is None else _array(direction, "direction", (3,), n)
    return points, contact, part, direction


def _map_row(fig, scene_axes, key_axes, points, contact, part, direction, camera: Camera,
             normals=None, label: str | None = None) -> None:
    """Contact, part and direction panels of one object (three scene axes, three key axes)."""
    ax_c, ax_p, ax_d = scene_axes
    window = _draw_points(fig, ax_c, [_Layer(points, contact_colours(contact), normals)], camera)
    _scale_bar(ax_c, window)
    _contact_key(fig, key_axes[0])
    ax_c.set_title(f"{label}: contact" if label else "contact", fontsize=8, pad=2)
    ax_p.set_title("part", fontsize=8, pad=2)
    ax_d.set_title("direction", fontsize=8, pad=2)
    if part is None:
        _no_map(ax_p, "part")
        key_axes[1].set_axis_off()
    else:
        _draw_points(fig, ax_p, [_Layer(points, fade(part_colours(part), contact), normals)], camera, window)
        draw_part_key(key_axes[1], _touched_parts(part, contact))
    if direction is None:
        _no_map(ax_d, "direction")
        key_axes[2].set_axis_off()
    else:
        _draw_points(fig, ax_d, [_Layer(points, fade(direction_colours(direction), contact), normals)], camera, window)
        _arrows(ax_d, camera, points, direction, contact, window)
        _direction_key(key_axes[2])


def _grid(fig, rows: int, cols: int, *, top: float, left: float = 0.0):
    """Scene and key axes for ``rows`` map rows of ``cols`` panels; fixed margins (inches)."""
    w, h = fig.get_figwidth(), fig.get_figheight()
    ratios = [PANEL_INCHES, KEY_INCHES] * rows
    gs = fig.add_gridspec(2 * rows, cols, height_ratios=ratios, left=left / w, right=1.0,
                          bottom=0.0, top=1.0 - top / h, hspace=0.0, wspace=0.0)
    scenes = [[fig.add_subplot(gs[2 * r, c]) for c in range(cols)] for r in range(rows)]
    keys = [[fig.add_subplot(gs[2 * r + 1, c]) for c in range(cols)] for r in range(rows)]
    return scenes, keys


TITLE_INCHES = 0.45  #: space above the panels for the figure title and panel titles
TITLE_SIZES = (9, 8, 7, 6)  #: figure title font sizes (pt) tried in turn until the title fits
TITLE_MARGIN_INCHES = 0.08  #: clear space kept between the title and the figure's left and right edges


def _suptitle(fig, text: str):
    """The figure title, shrunk (then wrapped onto two lines, then shortened with "…") to fit
    the figure's width, so that it is never cut off at the edges."""
    import textwrap

    from matplotlib.backends.backend_agg import FigureCanvasAgg

    renderer = FigureCanvasAgg(fig).get_renderer()
    room = (fig.get_figwidth() - 2 * TITLE_MARGIN_INCHES) * fig.dpi
    y = 1 - 0.06 / fig.get_figheight()

    def place(label: str, size: float):
        t = fig.suptitle(label, fontsize=size, y=y, va="top")
        return t, t.get_window_extent(renderer).width

    for size in TITLE_SIZES:
        t, width = place(text, size)
        if width <= room:
            return t
    chars = max(10, int(len(text) * room / width))
    lines = textwrap.wrap(text, chars)
    while True:
        label = "\n".join(lines[:2]) if len(lines) <= 2 else lines[0] + "\n" + lines[1].rstrip() + "…"
        t, width = place(label, TITLE_SIZES[-1])
        if width <= room or chars <= 10:
            return t
        chars -= max(1, chars // 10)
        lines = textwrap.wrap(text, chars)


def save_map_figure(
    path: str | os.PathLike,
    points,
    contact,
    part=None,
    direction=None,
    *,
    title: str | None = None,
    normals=None,
    view: ViewLike = MAP_VIEW,
) -> Path:
    """One PNG of the maps of one object: contact, part and direction panels, one camera.

    points: (N, 3) object points, metres. contact: (N,) in [0, 1], coloured by
    :data:`~cmt_core.viz.colours.CONTACT_CMAP` with a colour bar. part: (N,) int64 in
    [0, 16) or None, coloured by :data:`~cmt_core.viz.colours.PART_COLOURS` (faded where
    contact is low) with a legend of the touched parts. direction: (N, 3) unit or None,
    coloured RGB = (d + 1)/2 with arrows on touched points. normals: (N, 3), optional,
    for shading. view: a name of :data:`~cmt_core.viz.camera.VIEWS` or (elev, azim).
    Returns ``path``.
    """
    points, contact, part, direction = _check_maps(points, contact, part, direction)
    normals = None if normals is None else _array(normals, "normals", (3,), len(points))
    fig = new_figure(3 * PANEL_INCHES, PANEL_INCHES + KEY_INCHES + TITLE_INCHES)
    scenes, keys = _grid(fig, 1, 3, top=TITLE_INCHES)
    _map_row(fig, scenes[0], keys[0], points, contact, part, direction, Camera.view(view), normals)
    _suptitle(fig, title or f"maps on {len(points)} points")
    return save_figure(fig, path)


def save_transfer_figure(
    path: str | os.PathLike,
    template: Mapping,
    target: Mapping,
    *,
    title: str | None = None,
    view: ViewLike = MAP_VIEW,
) -> Path:
    """One PNG: rows template / target, columns contact / part / direction, one camera.

    template, target: dicts with ``points`` (N, 3) metres and ``contact`` (N,), optionally
    ``part`` (N,) int64, ``direction`` (N, 3), ``normals`` (N, 3) and ``name`` (row label).
    N may differ between the two. Returns ``path``.
    """
    camera = Camera.view(view)
    rows = []
    for default, d in (("template", template), ("target", target)):
        for key in ("points", "contact"):
            if key not in d or d[key] is None:
                raise ValueError(f"the {default} dict needs {key!r}")
        pts, c, p, dr = _check_maps(d["points"], d["contact"], d.get("part"), d.get("direction"))
        nrm = None if d.get("normals") is None else _array(d["normals"], "normals", (3,), len(pts))
        rows.append((str(d.get("name") or default), pts, c, p, dr, nrm))
    label_inches = 0.3
    fig = new_figure(3 * PANEL_INCHES + label_inches, 2 * (PANEL_INCHES + KEY_INCHES) + TITLE_INCHES)
    scenes, keys = _grid(fig, 2, 3, top=TITLE_INCHES, left=label_inches)
    for r, (name, pts, c, p, dr, nrm) in enumerate(rows):
        _map_row(fig, scenes[r], keys[r], pts, c, p, dr, camera, nrm)
        pos = scenes[r][0].get_position()
        fig.text(0.5 * label_inches / fig.get_figwidth(), (pos.y0 + pos.y1) / 2, name, rotation=90,
                 ha="center", va="center", fontsize=9, weight="bold")
    _suptitle(fig, title or "contact map transfer")
    return save_figure(fig, path)


def posed_hand_points(hand, pose) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Surface points (P, 3), normals (P, 3) and part ids (P,) of ``hand`` at one pose (9 + D,)."""
    import torch

    pose = torch.as_tensor(pose, dtype=hand.dtype, device=hand.device)
    if pose.ndim == 1:
        pose = pose[None]
    if pose.shape != (1, hand.pose_dim):
        raise ValueError(f"{hand.name}: pose must have shape ({hand.pose_dim},), got {tuple(pose.shape)}")
    with torch.no_grad():
        state = hand.forward(pose)
    return (state.surface_points[0].cpu().double().numpy(), state.surface_normals[0].cpu().double().numpy(),
            hand.surface_parts.cpu().numpy().astype(np.int64))


def save_grasp_figure(
    path: str | os.PathLike,
    hand,
    pose,
    object_points,
    object_contact=None,
    views: Sequence[ViewLike] = ("front", "side", "top"),
    *,
    object_normals=None,
    title: str | None = None,
) -> Path:
    """One PNG of a hand posed on an object, one panel per view.

    hand: a :class:`~cmt_core.hands.model.HandModel`; pose: (9 + D,) tensor in the object
    frame. object_points: (N, 3) metres; object_contact: (N,) in [0, 1] or None (grey).
    Hand surface points are coloured by canonical part. object_normals: (N, 3), optional,
    for shading. Returns ``path``.
    """
    hand_pts, hand_nrm, hand_parts = posed_hand_points(hand, pose)
    obj = _array(object_points, "object_points", (3,))
    contact = None if object_contact is None else _array(object_contact, "object_contact", (), len(obj))
    normals = None if object_normals is None else _array(object_normals, "object_normals", (3,), len(obj))
    views = list(views)
    if not views:
        raise ValueError("views must name at least one view")
    cameras = [Camera.view(v) for v in views]
    obj_rgb = np.tile(OBJECT_GREY, (len(obj), 1)) if contact is None else contact_colours(contact)
    fig = new_figure(len(views) * PANEL_INCHES, PANEL_INCHES + KEY_INCHES + TITLE_INCHES)
    scenes, keys = _grid(fig, 1, len(views), top=TITLE_INCHES)
    for i, (ax, cam) in enumerate(zip(scenes[0], cameras)):
        layers = [_Layer(obj, obj_rgb, normals), _Layer(hand_pts, part_colours(hand_parts), hand_nrm)]
        window = _draw_points(fig, ax, layers, cam)
        if i == 0:
            _scale_bar(ax, window)
        name = views[i] if isinstance(views[i], str) else f"elev {cam.elev:g}°, azim {cam.azim:g}°"
        ax.set_title(name, fontsize=8, pad=2)
    parts = sorted({int(p) for p in np.unique(hand_parts)})
    draw_part_key(keys[0][0], parts, note=f"{hand.name}: {len(parts)} parts")
    if contact is not None and len(views) > 1:
        _contact_key(fig, keys[0][1], "object contact")
    for ax in keys[0][1 if contact is None else 2:]:
        ax.set_axis_off()
    if contact is None and len(views) > 1:
        keys[0][1].set_axis_off()
    _suptitle(fig, title or f"{hand.name} grasp")
    return save_figure(fig, path)
