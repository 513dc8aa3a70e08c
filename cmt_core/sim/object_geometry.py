"""Object-side geometry every simulator backend shares: validation, distances, measures.

Built on trimesh directly (exact closest points on the triangles). Sign convention as
everywhere in cmt: signed distance **positive outside, negative inside**, metres.

The grasp measures reported in every :class:`~cmt_core.sim.result.GraspResult`:

- **penetration** (m): the deeper of (a) the deepest hand surface sample inside the object
  and (b) the deepest object surface sample inside the hand's collision geometry
  (``hand.signed_distance``). (b) is the paper's definition (object points into the hand);
  (a) catches a hand buried in a large object, where no object surface point is in the hand.
- **coverage**: fraction of hand surface samples within ±2 mm of the object surface (the
  paper's Cov., appendix A.4).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np
import torch

from ..errors import MeshError

COVERAGE_BAND = 0.002  #: m, the paper's ±2 mm contact band
OBJECT_SAMPLES = 2048  #: object surface samples tested against the hand for penetration
MAX_OBJECT_SIZE = 2.0  #: m; a bigger object is almost surely in millimetres
DEFAULT_DENSITY = 500.0  #: kg/m³, object density when no fixed mass is given (see :mod:`.physics`)
PIECES_KEY = "convex_pieces"  #: ``mesh.metadata`` key: (V_k, 3) vertex arrays of given convex pieces


def check_mesh(mesh) -> None:
    """Raise :class:`MeshError` (saying what to do) unless ``mesh`` can be simulated."""
    import trimesh

    if not isinstance(mesh, trimesh.Trimesh):
        raise MeshError(
            f"expected a trimesh.Trimesh object mesh, got {type(mesh).__name__}; "
            "load it with trimesh.load(path, force='mesh')"
        )
    if len(mesh.vertices) == 0 or len(mesh.faces) == 0:
        raise MeshError("the object mesh is empty (no vertices or no faces)")
    if not np.isfinite(mesh.vertices).all():
        raise MeshError("the object mesh has NaN or infinite vertices")
    extent = mesh.extents
    if float(extent.max()) > MAX_OBJECT_SIZE:
        raise MeshError(
            f"the object mesh is {extent.max():.1f} m across; cmt expects metres "
            "(scale a millimetre mesh by 0.001)"
        )
    if float(extent.min()) < 1e-5 or float(mesh.area) < 1e-10:
        raise MeshError(
            f"the object mesh is degenerate (extents {np.round(extent, 6).tolist()} m): "
            "it has no volume to simulate"
        )


def mesh_digest(mesh) -> str:
    """Content hash of a mesh (vertices as float64 and faces as int64, and its given convex
    pieces when ``mesh.metadata`` has them), hex."""
    h = hashlib.sha1()
    h.update(np.ascontiguousarray(mesh.vertices, dtype=np.float64).tobytes())
    h.update(np.ascontiguousarray(mesh.faces, dtype=np.int64).tobytes())
    for piece in given_pieces(mesh) or []:
        h.update(np.ascontiguousarray(piece, dtype=np.float64).tobytes())
    return h.hexdigest()


def given_pieces(mesh) -> list[np.ndarray] | None:
    """The convex pieces the user gave with ``mesh`` (``mesh.metadata[PIECES_KEY]``), or None."""
    meta = getattr(mesh, "metadata", None) or {}
    pieces = meta.get(PIECES_KEY)
    if not pieces:
        return None
    return [np.asarray(p, dtype=np.float64).reshape(-1, 3) for p in pieces]


@dataclass
class SurfaceQuery:
    """Closest points of query points (n, 3) on the object surface.

    Points farther than ``max_distance`` from the object's bounding box are not queried:
    their ``distance`` is ``+inf`` and the other fields are NaN.
    """

    closest: np.ndarray  #: (n, 3) closest surface point
    distance: np.ndarray  #: (n,) signed distance, positive outside
    normal: np.ndarray  #: (n, 3) outward unit normal of the closest triangle


class ObjectGeometry:
    """A validated object mesh (metres, object frame) with the queries the backends need.

    ``mass`` (kg) fixes the mass whatever the size; without it ``density`` (kg/m³) times the
    volume gives it. The volume is the mesh's when it is watertight and its convex hull's
    otherwise (an over-estimate, stated in :attr:`volume_source`).
    """

    def __init__(self, mesh, density: float = DEFAULT_DENSITY, mass: float | None = None):
        check_mesh(mesh)
        self.mesh = mesh
        self.digest = mesh_digest(mesh)
        self.watertight = bool(mesh.is_watertight)
        if self.watertight and abs(float(mesh.volume)) > 1e-12:
            solid = mesh
            self.volume_source = "mesh"
        else:
            solid = mesh.convex_hull
            self.volume_source = "convex hull (mesh is not watertight)"
        self.volume = abs(float(solid.volume))
        if self.volume < 1e-12:
            raise MeshError("the object mesh encloses no volume; it cannot be simulated")
        if mass is None:
            self.density = float(density)
            self.mass = self.volume * self.density
            self.mass_source = "density"
        else:
            self.mass = float(mass)
            self.density = self.mass / self.volume  #: kg/m³, the density that gives ``mass``
            self.mass_source = "fixed"
        self.pieces = given_pieces(mesh)  #: the user's convex pieces, or None
        self.centre_of_mass = np.asarray(solid.center_mass, dtype=np.float64)
        self.scale = float(np.linalg.norm(mesh.extents))  #: m, bounding-box diagonal
        self.bounds = np.asarray(mesh.bounds, dtype=np.float64)
        self._samples: np.ndarray | None = None

    # ------------------------------------------------------------------ queries
    def query(self, points: np.ndarray, max_distance: float = np.inf) -> SurfaceQuery:
        """Closest surface points and signed distances of (n, 3) object-frame points."""
        import trimesh

        points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        n = points.shape[0]
        closest = np.full((n, 3), np.nan)
        normal = np.full((n, 3), np.nan)
        distance = np.full(n, np.inf)
        lo, hi = self.bounds
        box_gap = np.linalg.norm(np.maximum(np.maximum(lo - points, points - hi), 0.0), axis=1)
        near = np.nonzero(box_gap <= max_distance)[0]
        if near.size == 0:
            return SurfaceQuery(closest, distance, normal)
        p = points[near]
        c, d, tri = trimesh.proximity.closest_point(self.mesh, p)
        fn = self.mesh.face_normals[tri]
        if self.watertight:
            inside = self.mesh.contains(p)
        else:  # sign of the nearest face's side: the robust fallback on open meshes
            inside = np.einsum("ij,ij->i", p - c, fn) < 0
        closest[near] = c
        normal[near] = fn
        distance[near] = np.where(inside, -d, d)
        return SurfaceQuery(closest, distance, normal)

    def surface_samples(self) -> np.ndarray:
        """(OBJECT_SAMPLES, 3) surface points, the same every call (seed 0)."""
        if self._samples is None:
            import trimesh

            pts, _ = trimesh.sample.sample_surface(self.mesh, OBJECT_SAMPLES, seed=0)
            self._samples = np.asarray(pts, dtype=np.float64)
        return self._samples

    # ------------------------------------------------------------------ measures
    def measure(self, hand, state, index: int = 0, hand_query: SurfaceQuery | None = None) -> dict:
        """Penetration (m), coverage and the hand-point query of grasp ``index`` of ``state``.

        ``state``: a :class:`~cmt_core.hands.model.HandState` in the object frame.
        """
        pts = state.surface_points[index].detach().double().cpu().numpy()
        if hand_query is None:
            hand_query = self.query(pts, max_distance=0.01)
        inside_object = np.where(np.isfinite(hand_query.distance), -hand_query.distance, -np.inf)
        pen_hand = max(0.0, float(inside_object.max())) if inside_object.size else 0.0
        samples = torch.as_tensor(self.surface_samples(), dtype=hand.dtype, device=hand.device)
        sub = _select_state(state, index)
        with torch.no_grad():
            sd_hand = hand.signed_distance(sub, samples[None])[0].double().cpu().numpy()
        pen_obj = max(0.0, float(-sd_hand.min()))
        coverage = float(np.mean(np.abs(hand_query.distance) <= COVERAGE_BAND))
        return {
            "penetration": max(pen_hand, pen_obj),
            "penetration_hand_in_object": pen_hand,
            "penetration_object_in_hand": pen_obj,
            "coverage": coverage,
            "query": hand_query,
        }


def _select_state(state, index: int):
    """The one-grasp :class:`HandState` ``index`` of a batched state."""
    from dataclasses import fields, replace

    kw = {}
    for f in fields(state):
        v = getattr(state, f.name)
        if isinstance(v, torch.Tensor) and v.ndim >= 1 and v.shape[0] == state.batch_size:
            kw[f.name] = v[index : index + 1]
    return replace(state, **kw)
