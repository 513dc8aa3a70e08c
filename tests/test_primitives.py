"""Signed distance to the hands' collision primitives (box, sphere, cylinder, capsule, convex piece)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import trimesh

from cmt_core.hands.primitives import KIND_CODES, local_signed_distance

F64 = torch.float64
#: (kind, dims) with dims as the primitives store them: box (x, y, z) sizes, sphere (r, -, -),
#: cylinder and capsule (radius, length along z, -), metres
CASES = [("box", (0.02, 0.03, 0.05)), ("sphere", (0.015, 0.0, 0.0)),
         ("cylinder", (0.01, 0.04, 0.0)), ("capsule", (0.008, 0.03, 0.0))]


def _mesh(kind: str, dims) -> trimesh.Trimesh:
    if kind == "box":
        return trimesh.creation.box(extents=dims)
    if kind == "sphere":
        return trimesh.creation.icosphere(subdivisions=5, radius=dims[0])
    return trimesh.creation.cylinder(radius=dims[0], height=dims[1], sections=256)


@pytest.mark.parametrize("kind,dims", CASES)
def test_matches_trimesh_signed_distance(kind, dims):
    """Against trimesh's exact distance to a fine tessellation (positive inside there), and
    for the capsule the distance to its axis segment, sampled every 1.5 µm, less the radius."""
    rng = np.random.default_rng(0)
    pts = rng.uniform(-0.04, 0.04, size=(400, 3))
    ours = local_signed_distance(torch.tensor([KIND_CODES[kind]]), torch.tensor([dims], dtype=F64),
                                 torch.as_tensor(pts)[None])[0].numpy()
    if kind == "capsule":  # trimesh's capsule mesh stops 0.24 mm short of its poles: brute force
        axis = np.linspace(-dims[1] / 2, dims[1] / 2, 20001)
        seg = np.stack([0 * axis, 0 * axis, axis], axis=-1)
        ref = np.linalg.norm(pts[:, None] - seg[None], axis=-1).min(-1) - dims[0]
    else:
        ref = -trimesh.proximity.signed_distance(_mesh(kind, dims), pts)
    assert np.abs(ours - ref).max() < 1e-4, f"{kind}: worst {np.abs(ours - ref).max() * 1000:.3f} mm"
    assert (np.sign(ours) == np.sign(ref))[np.abs(ref) > 1e-4].all()


@pytest.mark.parametrize("points", [64, 3])
def test_mixed_kinds_equal_each_primitive_alone(points):
    """Grouping primitives by kind (many points) or choosing per primitive (few points)
    gives every primitive the distance, and gradient, it has on its own."""
    from cmt_core.hands.primitives import Primitive, convex_piece, stack_planes

    g = torch.Generator().manual_seed(1)
    order = [0, 2, 1, 4, 3, 0, 3, 2, 1, 1, 5]  # kinds interleaved; 4 and 5: convex pieces of 60 and 8 vertices
    pieces = {4: convex_piece("l", _random_piece()), 5: convex_piece("l", np.mgrid[0:2, 0:2, 0:2].reshape(3, -1).T * 0.02)}
    prims = [pieces[i] if i in pieces else Primitive("l", CASES[i][0], CASES[i][1]) for i in order]
    kinds = torch.tensor([KIND_CODES[q.kind] for q in prims])
    dims = torch.tensor([q.dims for q in prims], dtype=F64)
    planes = stack_planes(prims)
    p = (torch.randn(2, len(order), points, 3, generator=g, dtype=F64) * 0.03).requires_grad_(True)
    together = local_signed_distance(kinds, dims, p, planes)
    assert together.shape == (2, len(order), points)
    (grad,) = torch.autograd.grad(together.sum(), p)
    for m in range(len(order)):
        q = p[:, m : m + 1].detach().requires_grad_(True)
        alone = local_signed_distance(kinds[m : m + 1], dims[m : m + 1], q, stack_planes(prims[m : m + 1]))
        (grad_alone,) = torch.autograd.grad(alone.sum(), q)
        assert torch.allclose(together[:, m : m + 1], alone, atol=1e-12)
        assert torch.allclose(grad[:, m : m + 1], grad_alone, atol=1e-12)


# ---------------------------------------------------------------------- convex pieces
def _random_piece() -> np.ndarray:
    """Vertices of a convex piece: the hull of points of a squashed, turned ellipsoid."""
    rng = np.random.default_rng(3)
    pts = rng.normal(size=(60, 3))
    pts = pts / np.linalg.norm(pts, axis=1, keepdims=True) * (0.03, 0.012, 0.02)
    return pts @ trimesh.transformations.rotation_matrix(0.7, [1.0, 0.3, 0.2])[:3, :3].T + (0.01, -0.005, 0.02)


def _ability_palm_piece(reference_dir) -> np.ndarray:
    """Vertices of the largest piece of the PSYONIC Ability hand's palm collision mesh (a
    convex decomposition written as one file)."""
    path = reference_dir / "hands" / "ability_hand" / "meshes" / "collision" / "FB_palm_ref_MIR.obj"
    if not path.is_file():
        pytest.skip(f"{path} is not present")
    mesh = trimesh.load(path, force="mesh")
    mesh.merge_vertices()
    return np.asarray(max(mesh.split(only_watertight=False), key=lambda b: b.area).vertices)


def _hull_distance(hull: trimesh.Trimesh, pts: np.ndarray) -> np.ndarray:
    """(S,) signed distance (negative inside) of points to a trimesh hull: the nearest of all
    its triangles (trimesh's per-triangle closest point; its proximity query can miss the
    nearest triangle by micrometres), signed by trimesh's containment."""
    tri = hull.triangles
    dist = np.stack([np.linalg.norm(trimesh.triangles.closest_point(tri, np.repeat(q[None], len(tri), 0)) - q, axis=1).min()
                     for q in pts])
    return np.where(hull.contains(pts), -dist, dist)


@pytest.fixture(params=["random", "ability palm"])
def piece_vertices(request):
    if request.param == "random":
        return _random_piece()
    return _ability_palm_piece(request.getfixturevalue("reference_dir"))


def test_convex_piece_matches_trimesh_inside_on_and_outside(piece_vertices):
    """A convex piece's signed distance (largest over its face planes) against trimesh's exact
    distance to the hull of the same vertices: equal inside and on it; outside positive and
    never more than the true distance, and equal straight out from a face."""
    from cmt_core.hands.primitives import convex_piece, sample_primitive_surface, signed_distances

    prim = convex_piece("l", piece_vertices)
    hull = trimesh.Trimesh(piece_vertices).convex_hull  # trimesh's own hull: + inside
    rng = np.random.default_rng(0)
    lo, hi = hull.bounds
    box = rng.uniform(lo - 0.01, hi + 0.01, size=(1500, 3))
    ours, ref = signed_distances((prim,), box)[0], _hull_distance(hull, box)
    inside = ref < -1e-6
    assert 100 < inside.sum() < len(box) - 100
    assert np.abs(ours[inside] - ref[inside]).max() < 1e-7
    assert (ours[~inside] > -1e-7).all() and (ours[~inside] <= ref[~inside] + 1e-7).all()
    assert (ours[ref > 1e-4] > 0).all()

    surface, normals = sample_primitive_surface(prim, 500, rng)
    assert np.abs(signed_distances((prim,), surface)[0]).max() < 1e-9
    assert np.abs(trimesh.proximity.signed_distance(hull, surface)).max() < 1e-7
    out = surface + 0.004 * normals  # straight out from a face: the nearest point of the piece is on it
    assert np.allclose(-trimesh.proximity.signed_distance(hull, out), 0.004, atol=1e-7)
    assert np.allclose(signed_distances((prim,), out)[0], 0.004, atol=1e-7)


def test_convex_piece_gradient_is_the_face_normal():
    from cmt_core.hands.primitives import convex_piece, sample_primitive_surface, stack_planes

    prim = convex_piece("l", _random_piece())
    surface, normals = sample_primitive_surface(prim, 50, np.random.default_rng(1))
    p = torch.as_tensor(surface + 0.002 * normals)[None].requires_grad_(True)  # (1, N, 3)
    d = local_signed_distance(torch.tensor([KIND_CODES["convex"]]), torch.tensor([prim.dims], dtype=F64), p,
                              stack_planes([prim]))
    (grad,) = torch.autograd.grad(d.sum(), p)
    assert torch.allclose(grad[0], torch.as_tensor(normals), atol=1e-9)


def test_convex_piece_needs_planes_and_a_solid():
    from cmt_core.hands.primitives import Primitive, convex_piece

    with pytest.raises(ValueError, match="face planes"):
        local_signed_distance(torch.tensor([KIND_CODES["convex"]]), torch.ones(1, 3, dtype=F64),
                              torch.zeros(1, 4, 3, dtype=F64))
    with pytest.raises(ValueError, match="not in one plane"):
        convex_piece("l", [[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]])
    with pytest.raises(ValueError, match="needs vertices"):
        Primitive("l", "convex", (0.01, 0.01, 0.01))


def test_convex_piece_obj_round_trip(tmp_path):
    """A piece written as OBJ (as `cmt hands new` writes them) reads back as the same hull."""
    from cmt_core.hands.primitives import convex_piece, read_convex_vertices, signed_distances, write_convex_obj

    prim = convex_piece("l", _random_piece())
    write_convex_obj(prim, tmp_path / "piece.obj")
    back = convex_piece("l", read_convex_vertices(tmp_path / "piece.obj"))
    pts = np.random.default_rng(2).uniform(-0.04, 0.05, size=(500, 3))
    assert np.allclose(signed_distances((prim,), pts), signed_distances((back,), pts), atol=1e-8)
    assert trimesh.load(tmp_path / "piece.obj", force="mesh").is_watertight


def test_simplified_hull_stays_within_its_tolerance():
    """The simplified hull keeps at most ``max_vertices`` of the points, and where it stops
    before that, every point lies within the tolerance of it; a piece it cannot simplify (a
    cube) is kept whole."""
    from cmt_core.hands.primitives import convex_piece, signed_distances, simplified_hull

    rng = np.random.default_rng(5)
    pts = rng.normal(size=(800, 3))
    pts = pts / np.linalg.norm(pts, axis=1, keepdims=True) * (0.03, 0.015, 0.02)
    for tolerance, most in ((0.002, 200), (0.0005, 24)):
        kept = simplified_hull(pts, tolerance=tolerance, max_vertices=most)
        assert len(kept) <= most and all((pts == k).all(1).any() for k in kept), "a subset of the points"
        outside = signed_distances((convex_piece("l", kept),), pts)[0].max()
        assert (outside <= tolerance) == (len(kept) < most), (len(kept), outside)
    cube = np.mgrid[0:2, 0:2, 0:2].reshape(3, -1).T * 0.02
    assert len(simplified_hull(cube)) == 8
