"""An orthographic camera for point pictures (object frame, metres, z up).

Points are projected to the screen and drawn far-to-near (painter's algorithm) as discs
sized from the cloud's point spacing, which reads as a surface without any 3-D toolkit and
stays fast for clouds of tens of thousands of points.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: named views: (elevation, azimuth) in degrees, matplotlib's convention (the camera sits
#: along (cos e cos a, cos e sin a, sin e) from the scene centre)
VIEWS: dict[str, tuple[float, float]] = {
    "iso": (25.0, -60.0),
    "front": (0.0, -90.0),   # from −y
    "back": (0.0, 90.0),     # from +y
    "side": (0.0, 0.0),      # from +x
    "left": (0.0, 180.0),    # from −x
    "top": (90.0, -90.0),    # from +z, x right, y up
    "bottom": (-90.0, -90.0),
}


@dataclass(frozen=True)
class Camera:
    """Orthographic view from elevation ``elev`` and azimuth ``azim`` (degrees)."""

    elev: float = 25.0
    azim: float = -60.0

    @classmethod
    def view(cls, view: "str | tuple[float, float] | Camera") -> "Camera":
        """A camera from a name of :data:`VIEWS`, an ``(elev, azim)`` pair or a camera."""
        if isinstance(view, Camera):
            return view
        if isinstance(view, str):
            if view not in VIEWS:
                raise ValueError(f"unknown view {view!r}; known views: {', '.join(VIEWS)}")
            return cls(*VIEWS[view])
        elev, azim = view
        return cls(float(elev), float(azim))

    def basis(self) -> np.ndarray:
        """(3, 3) rows: screen right, screen up, towards the camera (unit, orthonormal)."""
        e, a = np.radians(self.elev), np.radians(self.azim)
        right = np.array([-np.sin(a), np.cos(a), 0.0])
        up = np.array([-np.sin(e) * np.cos(a), -np.sin(e) * np.sin(a), np.cos(e)])
        toward = np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])
        return np.stack([right, up, toward])

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N, 3) points → screen (N, 2) metres and depth (N,) (larger is nearer)."""
        q = np.asarray(points, dtype=np.float64) @ self.basis().T
        return q[:, :2], q[:, 2]

    def project_vectors(self, vectors: np.ndarray) -> np.ndarray:
        """(N, 3) directions → (N, 2) their screen components."""
        return np.asarray(vectors, dtype=np.float64) @ self.basis()[:2].T

    def shade(self, normals: np.ndarray | None, depth: np.ndarray) -> np.ndarray:
        """(N,) brightness in [0.6, 1]: head-light Lambert on normals, else a depth cue."""
        if normals is not None:
            n = np.asarray(normals, dtype=np.float64)
            n = n / np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-9)
            return 0.6 + 0.4 * np.abs(n @ self.basis()[2])
        span = float(depth.max() - depth.min()) if depth.size else 0.0
        if span <= 0:
            return np.ones_like(depth)
        return 0.75 + 0.25 * (depth - depth.min()) / span

    def facing(self, normals: np.ndarray, *, tolerance: float = 0.2) -> np.ndarray:
        """(N,) bool: points whose outward normal does not face away (back-face culling).

        Drawn discs leave small gaps; culling keeps the far side of a thin object from
        showing through them. ``tolerance`` keeps silhouette points (n·v > −tolerance).
        """
        return np.asarray(normals, dtype=np.float64) @ self.basis()[2] > -tolerance


def frame(screen: np.ndarray, margin: float = 0.06) -> tuple[float, float, float]:
    """Centre (x, y) and half-width of a square window around (N, 2) screen points."""
    lo, hi = screen.min(0), screen.max(0)
    c = (lo + hi) / 2
    half = max(float((hi - lo).max()) / 2, 1e-4) * (1 + margin)
    return float(c[0]), float(c[1]), half


def point_spacing(points: np.ndarray) -> float:
    """Median nearest-neighbour distance of (N, 3) points (metres)."""
    from scipy.spatial import cKDTree

    pts = np.asarray(points, dtype=np.float64)
    if len(pts) < 2:
        return 1e-3
    d, _ = cKDTree(pts).query(pts, k=2)
    spacing = float(np.median(d[:, 1]))
    return spacing if spacing > 0 else 1e-3


def marker_area(points: np.ndarray, half_width: float, axes_inches: float, *, factor: float = 1.9) -> float:
    """Scatter marker area (points²) so discs of ``factor`` × the point spacing touch.

    half_width: half the window width in metres; axes_inches: the axes' width on paper.
    """
    px_per_m = axes_inches * 72.0 / (2 * half_width)
    diameter = factor * point_spacing(points) * px_per_m
    return float(np.clip(diameter, 1.0, 16.0) ** 2)
