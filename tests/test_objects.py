"""ObjectCloud loading/validation and the signed distances of cmt_core.objects."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
import trimesh
from scipy.spatial import cKDTree

from cmt_core.errors import MeshError
from cmt_core.objects import GridSDF, MeshSDF, MeshWarning, ObjectCloud, PointCloudSDF, estimate_normals, load_object

YCB = Path(__file__).resolve().parents[1].parent / "shared" / "reference" / "objects" / "ycb"
BOX_SIZE = (0.10, 0.06, 0.04)


def _category_names() -> list[str]:
    from cmt_core.data.categories import category_names

    return category_names()


def box_sdf(points: np.ndarray, size=BOX_SIZE) -> np.ndarray:
    """Exact signed distance to an origin-centred box (positive outside)."""
    q = np.abs(points) - np.asarray(size) / 2
    outside = np.linalg.norm(np.maximum(q, 0), axis=-1)
    inside = np.minimum(q.max(-1), 0)
    return outside + inside


@pytest.fixture(scope="module")
def box_cloud() -> ObjectCloud:
    return ObjectCloud.from_mesh(trimesh.creation.box(BOX_SIZE), 1024, seed=0)


def near_surface_queries(mesh, n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    pts, face = trimesh.sample.sample_surface(mesh, n, seed=seed)
    offset = rng.uniform(-0.02, 0.02, (n, 1))
    return pts + mesh.face_normals[face] * offset + rng.normal(0, 0.002, (n, 3))


# ----------------------------------------------------------------------------- ObjectCloud
def test_mesh_cloud_points_on_surface_with_outward_unit_normals(box_cloud):
    pts, nrm = box_cloud.points.numpy(), box_cloud.normals.numpy()
    assert box_cloud.points.shape == (1024, 3) and box_cloud.points.dtype == torch.float32
    assert np.abs(box_sdf(pts)).max() < 1e-6
    assert np.allclose(np.linalg.norm(nrm, axis=1), 1, atol=1e-5)
    assert (box_sdf(pts + 0.002 * nrm) > 0.0019).all()  # outward


def test_sampling_is_even_and_seeded(box_cloud):
    d, _ = cKDTree(box_cloud.points.numpy()).query(box_cloud.points.numpy(), k=2)
    spacing = d[:, 1]
    # farthest-point sampling: no near-duplicates (random sampling has min/mean ≈ 0.02)
    assert spacing.min() > 0.4 * spacing.mean()
    again = ObjectCloud.from_mesh(trimesh.creation.box(BOX_SIZE), 1024, seed=0)
    other = ObjectCloud.from_mesh(trimesh.creation.box(BOX_SIZE), 1024, seed=1)
    assert torch.equal(again.points, box_cloud.points)
    assert not torch.equal(other.points, box_cloud.points)


def test_inverted_mesh_gets_outward_normals():
    mesh = trimesh.creation.box(BOX_SIZE)
    mesh.invert()
    cloud = ObjectCloud.from_mesh(mesh, 256)
    assert (box_sdf(cloud.points.numpy() + 0.002 * cloud.normals.numpy()) > 0).all()


def test_millimetre_mesh_raises_and_suggests_scale():
    mesh = trimesh.creation.box((100.0, 60.0, 40.0))  # millimetres
    with pytest.raises(MeshError, match=r"--scale 0\.001"):
        ObjectCloud.from_mesh(mesh, 64)
    cloud = ObjectCloud.from_mesh(mesh, 64, scale=0.001)
    assert cloud.extent == pytest.approx(0.1, abs=2e-3) and cloud.scale == 0.001


def test_empty_mesh_raises():
    with pytest.raises(MeshError, match="empty"):
        ObjectCloud.from_mesh(trimesh.Trimesh(np.zeros((0, 3)), np.zeros((0, 3), dtype=int)), 64)


def test_nan_vertices_raise():
    mesh = trimesh.creation.box(BOX_SIZE)
    vertices = mesh.vertices.copy()
    vertices[3] = np.nan
    with pytest.raises(MeshError, match="NaN"):
        ObjectCloud.from_mesh(trimesh.Trimesh(vertices, mesh.faces, process=False), 64)


def test_degenerate_mesh_raises():
    v = np.array([[0, 0, 0], [0.05, 0, 0], [0.1, 0, 0]], dtype=float)  # collinear
    with pytest.raises(MeshError, match="degenerate|empty"):
        ObjectCloud.from_mesh(trimesh.Trimesh(v, [[0, 1, 2]], process=False), 64)


def test_non_watertight_mesh_warns_and_keeps_far_signs():
    mesh = trimesh.creation.box(BOX_SIZE)
    mesh.update_faces(np.arange(len(mesh.faces)) != 0)  # a hole in one face
    with pytest.warns(MeshWarning, match="not watertight"):
        cloud = ObjectCloud.from_mesh(mesh, 256)
    sdf = cloud.sdf()
    q = torch.tensor([[0.0, 0.0, 0.0], [0.0, 0.0, 0.1], [0.2, 0.0, 0.0], [0.0, 0.01, 0.0]])
    assert (torch.sign(sdf(q)) == torch.tensor([-1.0, 1.0, 1.0, -1.0])).all()


def test_point_cloud_normals_estimated_outward_on_sphere(tmp_path):
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(3000, 3))
    pts = 0.05 * pts / np.linalg.norm(pts, axis=1, keepdims=True)
    np.save(tmp_path / "sphere.npy", pts)
    cloud = load_object(tmp_path / "sphere.npy", 512)
    radial = cloud.points / cloud.points.norm(dim=1, keepdim=True)
    cos = (cloud.normals * radial).sum(1)
    assert cloud.mesh is None and cloud.cloud_points.shape == (3000, 3)
    assert cos.min() > 0.95


def test_estimated_normals_orient_concave_bowl_inner_side():
    # a thick hemispherical shell (r 40-50 mm): the inner surface's outward normals point to the centre
    rng = np.random.default_rng(1)
    dirs = rng.normal(size=(6000, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    dirs[:, 2] = -np.abs(dirs[:, 2])
    outer, inner = 0.05 * dirs[:3000], 0.04 * dirs[3000:]
    ang = rng.uniform(0, 2 * np.pi, 600)
    rad = rng.uniform(0.04, 0.05, 600)
    rim = np.stack([rad * np.cos(ang), rad * np.sin(ang), np.zeros(600)], 1)
    pts = np.concatenate([outer, inner, rim])
    n = estimate_normals(pts)
    assert ((n[:3000] * dirs[:3000]).sum(1) > 0).mean() > 0.97
    assert ((n[3000:6000] * dirs[3000:]).sum(1) < 0).mean() > 0.97


def test_point_cloud_given_inward_normals_are_flipped(tmp_path):
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(1000, 3))
    pts = 0.05 * pts / np.linalg.norm(pts, axis=1, keepdims=True)
    np.savez(tmp_path / "sphere.npz", points=pts, normals=-pts / 0.05)
    cloud = ObjectCloud.from_file(tmp_path / "sphere.npz", 256)
    assert ((cloud.normals * cloud.points).sum(1) > 0).all()


def test_ply_point_cloud_with_normals(tmp_path):
    s = trimesh.creation.icosphere(3, 0.05)
    v, n = s.vertices, s.vertex_normals
    header = (
        f"ply\nformat ascii 1.0\nelement vertex {len(v)}\n"
        + "".join(f"property float {c}\n" for c in ("x", "y", "z", "nx", "ny", "nz"))
        + "end_header\n"
    )
    (tmp_path / "cloud.ply").write_text(header + "\n".join(" ".join(f"{x:.6f}" for x in r) for r in np.hstack([v, n])))
    cloud = ObjectCloud.from_file(tmp_path / "cloud.ply", 128)
    assert cloud.mesh is None
    assert ((cloud.normals * cloud.points / 0.05).sum(1) > 0.99).all()


@pytest.mark.parametrize("suffix", [".obj", ".stl", ".ply", ".off", ".glb"])
def test_mesh_file_formats(tmp_path, suffix):
    path = tmp_path / f"box{suffix}"
    trimesh.creation.box(BOX_SIZE).export(path)
    cloud = ObjectCloud.from_file(path, 128)
    assert cloud.mesh is not None and cloud.source == str(path)
    assert np.abs(box_sdf(cloud.points.numpy())).max() < 1e-5


def test_bad_files_raise(tmp_path):
    with pytest.raises(MeshError, match="does not exist"):
        ObjectCloud.from_file(tmp_path / "missing.obj")
    (tmp_path / "x.abc").write_text("0 0 0\n")
    with pytest.raises(MeshError, match="unsupported"):
        ObjectCloud.from_file(tmp_path / "x.abc")
    np.save(tmp_path / "bad.npy", np.zeros((10, 4)))
    with pytest.raises(MeshError, match=r"\(M, 3\)"):
        ObjectCloud.from_file(tmp_path / "bad.npy")


# ----------------------------------------------------------------------------- refused objects
def test_garbage_file_and_empty_file_get_different_messages(tmp_path):
    (tmp_path / "empty.obj").write_text("")
    (tmp_path / "notes.obj").write_text("shopping list: milk, eggs\nthis is not a mesh\n")
    with pytest.raises(MeshError) as empty:
        ObjectCloud.from_file(tmp_path / "empty.obj")
    with pytest.raises(MeshError) as garbage:
        ObjectCloud.from_file(tmp_path / "notes.obj")
    assert "no geometry" in str(empty.value) and "empty" in str(empty.value)
    assert "could not be read as OBJ" in str(garbage.value) and "no geometry" not in str(garbage.value)


def test_binary_garbage_stl_is_unreadable_not_empty(tmp_path):
    (tmp_path / "noise.stl").write_bytes(np.random.default_rng(0).bytes(3000))
    with pytest.raises(MeshError, match="could not be read as STL"):
        ObjectCloud.from_file(tmp_path / "noise.stl")


def test_single_triangle_is_refused(tmp_path):
    (tmp_path / "tri.obj").write_text("v 0 0 0\nv 0.05 0 0\nv 0 0.05 0\nf 1 2 3\n")
    with pytest.raises(MeshError, match="single triangle"):
        ObjectCloud.from_file(tmp_path / "tri.obj")


def test_too_few_faces_after_cleaning_are_refused():
    v = [[0, 0, 0], [0.05, 0, 0], [0, 0.05, 0], [0.05, 0.05, 0.02]]
    faces = [[0, 1, 2], [1, 3, 2], [0, 1, 2], [2, 1, 0]]  # a duplicate and a reversed duplicate
    with pytest.raises(MeshError, match=r"only 2 faces after removing degenerate and duplicate"):
        ObjectCloud.from_mesh(trimesh.Trimesh(v, faces, process=False), 64)


def test_flat_mesh_without_volume_is_refused():
    sheet = trimesh.creation.box((0.08, 0.06, 0.0))
    with pytest.raises(MeshError, match="flat"):
        ObjectCloud.from_mesh(sheet, 64)


def test_tiny_surface_area_is_refused():
    needle = trimesh.creation.box((0.012, 0.0012, 0.0012))  # 1.2 cm long, 0.6 cm² of surface
    with pytest.raises(MeshError, match=r"surface of only .* cm²"):
        ObjectCloud.from_mesh(needle, 64)


@pytest.mark.parametrize(("size", "pattern"), [(0.005, r"at least 1 cm.*--scale"), (100.0, r"--scale 0\.001"),
                                               (2.5, r"--scale 0\.01")])
def test_bounding_box_outside_hand_sizes_suggests_scale(size, pattern):
    with pytest.raises(MeshError, match=pattern):
        ObjectCloud.from_mesh(trimesh.creation.box((size, 0.6 * size, 0.4 * size)), 64)


def test_flat_point_cloud_is_refused():
    rng = np.random.default_rng(0)
    pts = np.c_[rng.uniform(-0.05, 0.05, (500, 2)), np.zeros(500)]
    with pytest.raises(MeshError, match="flat"):
        ObjectCloud.from_points(pts, n_points=64)


# ----------------------------------------------------------------------------- .xyz point clouds
def _sphere_points(n: int = 2000, r: float = 0.05) -> np.ndarray:
    pts = np.random.default_rng(0).normal(size=(n, 3))
    return r * pts / np.linalg.norm(pts, axis=1, keepdims=True)


def test_xyz_round_trip_estimates_outward_normals(tmp_path):
    pts = _sphere_points()
    np.savetxt(tmp_path / "sphere.xyz", pts, fmt="%.7f", header="x y z")
    cloud = ObjectCloud.from_file(tmp_path / "sphere.xyz", 512)
    assert cloud.mesh is None and cloud.cloud_points.shape == (2000, 3)
    d, _ = cKDTree(pts).query(cloud.points.numpy())
    assert d.max() < 1e-6  # the file's own points, not resampled
    assert ((cloud.normals * cloud.points / 0.05).sum(1) > 0.95).all()


def test_xyz_with_normals_and_commas_uses_the_file_normals(tmp_path):
    pts = _sphere_points(800)
    nrm = pts / 0.05
    lines = [",".join(f"{x:.7f}" for x in row) for row in np.hstack([pts, nrm])]
    (tmp_path / "sphere.xyz").write_text("\n".join(lines) + "\n")
    cloud = ObjectCloud.from_file(tmp_path / "sphere.xyz", 256)
    radial = cloud.points / cloud.points.norm(dim=1, keepdim=True)
    assert ((cloud.normals * radial).sum(1) > 0.9999).all()


def test_xyz_colour_columns_are_not_taken_for_normals(tmp_path):
    pts = _sphere_points(1500)
    rgb = np.tile([200.0, 30.0, 30.0], (len(pts), 1))
    np.savetxt(tmp_path / "red.xyz", np.hstack([pts, rgb]), fmt="%.7f")
    cloud = ObjectCloud.from_file(tmp_path / "red.xyz", 256)
    assert torch.allclose(cloud.normals.norm(dim=1), torch.ones(256), atol=1e-5)
    assert ((cloud.normals * cloud.points / 0.05).sum(1) > 0.95).all()


def test_bad_xyz_files_are_refused_with_the_format(tmp_path):
    (tmp_path / "words.xyz").write_text("0.1 0.2 zero\n")
    with pytest.raises(MeshError, match=r"could not be read as XYZ: line 1"):
        ObjectCloud.from_file(tmp_path / "words.xyz")
    (tmp_path / "empty.xyz").write_text("# nothing\n")
    with pytest.raises(MeshError, match="no geometry"):
        ObjectCloud.from_file(tmp_path / "empty.xyz")


_YCB_FILES = sorted(YCB.glob("*/nontextured.stl")) if YCB.is_dir() else []


@pytest.mark.parametrize("path", [pytest.param(f, id=f.parent.name) for f in _YCB_FILES]
                         or [pytest.param(None, marks=pytest.mark.skip(reason="../shared/reference is not present"))])
@pytest.mark.filterwarnings("ignore::cmt_core.objects.MeshWarning")
def test_real_ycb_meshes_pass_the_checks(path):
    assert ObjectCloud.from_file(path, 64).extent > 0.05


@pytest.mark.parametrize("category", _category_names())
def test_generated_categories_pass_the_checks(category):
    from cmt_core.data.categories import generate

    assert ObjectCloud.from_mesh(generate(category, 0).mesh, 64).extent > 0.05


# ----------------------------------------------------------------------------- signed distance
def test_mesh_sdf_matches_exact_box_distance():
    sdf = MeshSDF(trimesh.creation.box(BOX_SIZE))
    rng = np.random.default_rng(0)
    q = rng.uniform(-0.1, 0.1, (2000, 3))
    got = sdf(torch.tensor(q, dtype=torch.float32)).numpy()
    assert np.abs(got - box_sdf(q)).max() < 1e-6


def test_mesh_sdf_matches_trimesh_on_sphere():
    mesh = trimesh.creation.icosphere(3, 0.05)
    q = near_surface_queries(mesh, 512)
    ref = -trimesh.proximity.signed_distance(mesh, q)
    got = MeshSDF(mesh)(torch.tensor(q)).numpy()
    near = np.abs(ref) < 0.02
    assert np.abs(got - ref)[near].mean() < 1e-5
    assert (np.sign(got) == np.sign(ref)).mean() == 1.0


@pytest.mark.skipif(not YCB.exists(), reason="needs ../shared/reference/objects/ycb")
@pytest.mark.parametrize("name", ["013_apple", "048_hammer"])
def test_mesh_sdf_matches_trimesh_on_ycb(name):
    cloud = ObjectCloud.from_file(YCB / name / "nontextured.stl", 256)
    q = near_surface_queries(cloud.mesh, 384)
    ref = -trimesh.proximity.signed_distance(cloud.mesh, q)
    got = cloud.sdf()(torch.tensor(q, dtype=torch.float32)).numpy()
    near = np.abs(ref) < 0.02
    assert np.abs(got - ref)[near].mean() < 0.5e-3  # the accuracy target: 0.5 mm
    assert (np.sign(got) == np.sign(ref))[np.abs(ref) > 1e-4].mean() >= 0.99
    on_surface = cloud.sdf()(cloud.points).abs()  # sampled points lie on the surface
    assert float(on_surface.mean()) < 1e-5 and float(on_surface.max()) < 1e-3


def test_sdf_gradient_is_the_unit_normal_direction():
    sdf = MeshSDF(trimesh.creation.box(BOX_SIZE))
    q = torch.tensor([[0.0, 0.0, 0.03], [0.0, 0.0, 0.01], [0.07, 0.0, 0.0], [0.0, 0.0, 0.02]], requires_grad=True)
    sdf(q).sum().backward()
    # outside above the top face, inside below it (the SDF still grows outward), beside the
    # +x face, and exactly on the top face
    expected = torch.tensor([[0, 0, 1.0], [0, 0, 1.0], [1.0, 0, 0], [0, 0, 1.0]])
    assert torch.allclose(q.grad, expected, atol=1e-5)
    out = sdf.query(q.detach())
    assert torch.allclose(out.gradient[:3], expected[:3], atol=1e-5)
    assert torch.allclose(out.normal[0], torch.tensor([0, 0, 1.0]))


def test_sdf_shapes_and_bad_input():
    sdf = MeshSDF(trimesh.creation.box(BOX_SIZE))
    assert sdf(torch.zeros(4, 7, 3)).shape == (4, 7)
    assert sdf(torch.zeros(7, 3)).shape == (7,)
    with pytest.raises(ValueError, match="NaN"):
        sdf(torch.full((2, 3), float("nan")))
    with pytest.raises(ValueError, match=r"\(\.\.\., 3\)"):
        sdf(torch.zeros(2, 2))


def test_sdf_is_cached_per_object(box_cloud):
    assert box_cloud.sdf() is box_cloud.sdf()
    assert box_cloud.sdf("mesh") is box_cloud.sdf()


def test_grid_sdf_accuracy_and_continuity_outside_the_grid(box_cloud):
    grid = box_cloud.sdf("grid", resolution=48)
    assert isinstance(grid, GridSDF)
    rng = np.random.default_rng(0)
    q = rng.uniform(-0.07, 0.07, (2000, 3))
    err = np.abs(grid(torch.tensor(q, dtype=torch.float32)).numpy() - box_sdf(q))
    assert err.mean() < 0.5e-3
    # far outside the padded box: still positive, continuous, ≈ true distance
    far = torch.tensor([[0.3, 0.0, 0.0], [0.3001, 0.0, 0.0]], requires_grad=True)
    d = grid(far)
    d.sum().backward()
    assert torch.isfinite(far.grad).all()
    d = d.detach()
    assert float(d[0]) == pytest.approx(0.25, abs=2e-3) and abs(float(d[1] - d[0]) - 1e-4) < 2e-5


def test_point_cloud_sdf_sign_and_accuracy():
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(4000, 3))
    pts = 0.05 * pts / np.linalg.norm(pts, axis=1, keepdims=True)
    sdf = PointCloudSDF(pts, pts / 0.05)
    q = rng.normal(size=(1000, 3))
    q = q / np.linalg.norm(q, axis=1, keepdims=True) * rng.uniform(0.01, 0.12, (1000, 1))
    true = np.linalg.norm(q, axis=1) - 0.05
    got = sdf(torch.tensor(q, dtype=torch.float32)).numpy()
    assert (np.sign(got) == np.sign(true))[np.abs(true) > 1e-3].all()
    assert np.abs(got - true)[np.abs(true) < 0.02].mean() < 1e-3


def test_point_cloud_object_uses_point_sdf(tmp_path):
    s = trimesh.creation.icosphere(3, 0.05)
    cloud = ObjectCloud.from_points(s.vertices, None, 256)
    sdf = cloud.sdf()
    assert isinstance(sdf, PointCloudSDF)
    d = sdf(torch.tensor([[0.0, 0.0, 0.0], [0.0, 0.0, 0.08]]))
    assert d[0] < -0.03 and d[1] > 0.02
    with pytest.raises(MeshError, match="no mesh"):
        cloud.sdf("mesh")


def test_grid_sdf_gradient_is_that_of_its_interpolant():
    """The saved gradient equals finite differences of the grid's own values (float64)."""
    mesh = trimesh.creation.cylinder(radius=0.03, height=0.10, sections=48)
    grid = GridSDF(MeshSDF(mesh), mesh.bounds, resolution=24, dtype=torch.float64)
    q = ((torch.rand(300, 3, generator=torch.Generator().manual_seed(0), dtype=torch.float64) - 0.5) * 0.3)
    q.requires_grad_(True)  # inside the box and up to ~10 cm outside it
    assert torch.autograd.gradcheck(grid, (q,), eps=1e-7, atol=1e-5)
