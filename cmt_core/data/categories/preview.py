"""Pictures of generated objects: a contact sheet of one instance per category.

``python -m cmt_core.data.categories.preview /tmp/categories.png [--seed 0]`` or
:func:`contact_sheet`. Faces are coloured by semantic part and shaded by a fixed light, so
shapes and labels can both be checked by eye. matplotlib only (no OpenGL).
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from .labelled import LabelledMesh

#: part colours: one per part index within a category (tab10-like, readable on white)
PALETTE = np.array([
    [0.60, 0.62, 0.66], [0.12, 0.47, 0.71], [1.00, 0.50, 0.05], [0.17, 0.63, 0.17],
    [0.84, 0.15, 0.16], [0.58, 0.40, 0.74], [0.55, 0.34, 0.29], [0.89, 0.47, 0.76],
    [0.74, 0.74, 0.13], [0.09, 0.75, 0.81],
])
LIGHT = np.array([0.35, -0.55, 0.75]) / np.linalg.norm([0.35, -0.55, 0.75])


def _face_colours(lm: LabelledMesh) -> np.ndarray:
    base = PALETTE[lm.face_labels % len(PALETTE)]
    shade = 0.45 + 0.55 * np.clip(lm.mesh.face_normals @ LIGHT, 0.0, 1.0)
    return np.clip(base * shade[:, None], 0.0, 1.0)


def draw(ax, lm: LabelledMesh, *, elev: float = 22.0, azim: float = -58.0,
         title: str | None = None, legend: bool = True) -> None:
    """Draw ``lm`` on a matplotlib 3-D axis, faces coloured by part, equal aspect."""
    from matplotlib.patches import Patch
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    # back-face culling: matplotlib sorts polygons by depth only, so hidden faces would
    # otherwise bleed through thin objects
    e, a = np.radians(elev), np.radians(azim)
    view = np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])
    keep = lm.mesh.face_normals @ view > -0.05
    tri = lm.mesh.vertices[lm.mesh.faces[keep]]
    colours = _face_colours(lm)[keep]
    # edges in the face colour close the hairline gaps between adjacent polygons
    coll = Poly3DCollection(tri, facecolors=colours, edgecolors=colours, linewidths=0.15)
    ax.add_collection3d(coll)
    lo, hi = lm.mesh.bounds
    c, r = (lo + hi) / 2, (hi - lo).max() / 2
    ax.set_xlim(c[0] - r, c[0] + r)
    ax.set_ylim(c[1] - r, c[1] + r)
    ax.set_zlim(c[2] - r, c[2] + r)
    ax.set_box_aspect((1, 1, 1))
    ax.view_init(elev=elev, azim=azim)
    ax.set_axis_off()
    ext = lm.mesh.extents * 100
    ax.set_title(title or f"{lm.category} #{lm.seed}\n{ext[0]:.1f}×{ext[1]:.1f}×{ext[2]:.1f} cm",
                 fontsize=7, pad=0)
    if legend:
        present = set(lm.present_parts())
        handles = [Patch(color=PALETTE[i % len(PALETTE)], label=n)
                   for i, n in enumerate(lm.part_names) if n in present]
        ax.legend(handles=handles, loc="lower left", fontsize=4.5, frameon=False,
                  handlelength=0.8, borderaxespad=0.0, labelspacing=0.15)


#: per-category camera (elevation, azimuth) showing the distinctive parts
VIEWS = {
    "eyeglasses": (18.0, -62.0),
    "phone": (35.0, -60.0),
    "frying_pan": (35.0, -70.0),
    "bowl": (35.0, -60.0),
    "mouse": (30.0, -50.0),
    "game_controller": (40.0, -75.0),
    "headphones": (12.0, -70.0),
    "knife": (15.0, -80.0),
    "camera": (18.0, -30.0),
}


def contact_sheet(path: str | os.PathLike = "/tmp/categories.png", *, seed: int = 0,
                  categories: Sequence[str] | None = None, columns: int = 6,
                  dpi: int = 150) -> Path:
    """Render one instance (``seed``) of each category into a PNG grid at ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .registry import CATEGORIES, get_category

    names = list(categories) if categories is not None else list(CATEGORIES)
    rows = int(np.ceil(len(names) / columns))
    fig = plt.figure(figsize=(columns * 2.3, rows * 2.5))
    for i, name in enumerate(names):
        spec = get_category(name)
        lm = spec.generate(seed)
        ax = fig.add_subplot(rows, columns, i + 1, projection="3d")
        elev, azim = VIEWS.get(spec.name, (22.0, -58.0))
        ext = lm.mesh.extents * 100
        draw(ax, lm, elev=elev, azim=azim,
             title=f"{spec.title} ({spec.split}) #{seed}\n{ext[0]:.1f}×{ext[1]:.1f}×{ext[2]:.1f} cm")
    fig.subplots_adjust(left=0.0, right=1.0, bottom=0.0, top=0.97, wspace=0.0, hspace=0.12)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def main(argv: Sequence[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description="Render one generated instance per category.")
    ap.add_argument("path", nargs="?", default="/tmp/categories.png")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--categories", nargs="*", default=None)
    ap.add_argument("--columns", type=int, default=6)
    args = ap.parse_args(argv)
    out = contact_sheet(args.path, seed=args.seed, categories=args.categories, columns=args.columns)
    print(out)


if __name__ == "__main__":
    main()
