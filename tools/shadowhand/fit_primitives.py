"""Maintenance tool: fit collision primitives to the ShadowHand's real link meshes.

Not installed with cmt. It was run once to size the primitives that ``build_urdf.py`` (beside
it) holds in its table; rerun it when the table's structure changes::

    python tools/shadowhand/fit_primitives.py /path/to/reference/hands/shadow_hand

For every link whose real collision geometry is a mesh, it samples the mesh surface
densely and optimises the centres and sizes of a fixed set of primitives (axis and kind
chosen by hand from the mesh's cross-section profile) with Adam, minimising

    mean_{mesh samples m} |sdf_union(m)|  +  mean_{exposed primitive samples s} dist(s, mesh)

i.e. a two-sided surface distance: the mesh lies on the primitive surface and the
primitive surface (the part not buried in another primitive) lies on the mesh. It prints
both mean distances (mm), the share of primitive surface samples within 5 mm of the mesh,
and the fitted centres and sizes in metres, rounded to 0.1 mm.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np
import torch

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # the checkout, for cmt_core

from cmt_core.hands.primitives import local_signed_distance  # noqa: E402
from cmt_core.hands.urdf_tools import rpy_matrix  # noqa: E402

#: link kind → (mesh file relative to the reference folder, mesh scale, primitives).
#: A primitive is (kind, axis, centre, dims) with axis the direction of a cylinder's
#: length ("x", "y", "z"); dims: sphere (r,), cylinder (r, length), box (x, y, z).
#: Centres and dims are initial guesses in metres (from the mesh bounding boxes).
FITS: dict[str, tuple[str, float, list]] = {
    "knuckle": ("meshes/collision/f_knuckle_E3M5.obj", 1.0, [("cylinder", "x", (0, 0, 0), (0.008, 0.012))]),
    "distal": (
        "meshes/collision/f_distal_pst.obj",
        1e-3,
        [("cylinder", "z", (0, 0, 0.014), (0.008, 0.018)), ("sphere", None, (0, 0.0005, 0.024), (0.0075,))],
    ),
    "thproximal": (
        "meshes/collision/th_proximal_E3M5.obj",
        1e-3,
        [
            ("sphere", None, (0, 0, 0.0), (0.013,)),
            ("cylinder", "z", (0, 0, 0.008), (0.0125, 0.016)),
            ("cylinder", "z", (0, 0, 0.022), (0.0105, 0.016)),
        ],
    ),
    "thmiddle": (
        "meshes/collision/th_middle_E3M5.obj",
        1e-3,
        [
            ("cylinder", "z", (0, 0, 0.015), (0.010, 0.012)),
            ("cylinder", "z", (0, 0, 0.030), (0.011, 0.020)),
            ("sphere", None, (0, 0, 0.036), (0.009,)),
        ],
    ),
    "thdistal": (
        "meshes/visual/th_distal_pst.obj",
        1e-3,
        [("cylinder", "z", (0, 0.0005, 0.014), (0.0100, 0.020)), ("sphere", None, (0, 0.001, 0.026), (0.0085,))],
    ),
    "forearm": (
        "meshes/collision/forearm_E3M5.obj",
        1e-3,
        [
            ("cylinder", "z", (0, 0, 0.0914), (0.0675, 0.1828)),
            ("cylinder", "z", (0, 0, 0.148), (0.0715, 0.024)),
        ],
    ),
}

_AXIS = {"x": (0.0, math.pi / 2, 0.0), "y": (math.pi / 2, 0.0, 0.0), "z": (0.0, 0.0, 0.0), None: (0.0, 0.0, 0.0)}
_KIND = {"box": 0, "sphere": 1, "cylinder": 2}




def _unit_samples(kind: str, n: int, rng) -> np.ndarray:
    """(n, 3) samples of a unit primitive, scaled by the fitted sizes in ``fit``.

    sphere: unit directions; cylinder: (cos θ, sin θ, t) on the side (t in ±0.5) and
    (ρ cos θ, ρ sin θ, ±0.5) on the caps; box: points on the faces of the unit cube.
    """
    if kind == "sphere":
        u = rng.normal(size=(n, 3))
        return u / np.linalg.norm(u, axis=1, keepdims=True)
    if kind == "cylinder":
        th = rng.uniform(0, 2 * math.pi, n)
        side = rng.uniform(size=n) < 0.75
        rho = np.where(side, 1.0, np.sqrt(rng.uniform(size=n)))
        t = np.where(side, rng.uniform(-0.5, 0.5, n), np.where(rng.uniform(size=n) < 0.5, 0.5, -0.5))
        return np.stack([rho * np.cos(th), rho * np.sin(th), t], 1)
    face = rng.integers(0, 6, n)
    u = rng.uniform(-0.5, 0.5, (n, 3))
    u[np.arange(n), face // 2] = np.where(face % 2 == 0, 0.5, -0.5)
    return u


def _outer_samples(mesh, n: int, seed: int) -> np.ndarray:
    """``n`` surface samples of ``mesh``, less those on faces interior to the solid.

    A sample is interior when the points 0.5 mm either side of it (along its face normal)
    both lie inside some closed body of the mesh: the forearm's collision mesh is three
    stacked closed shells whose shared discs are inside the forearm, not on it; the thumb
    meshes have such discs too.
    """
    import trimesh

    pts, faces = trimesh.sample.sample_surface(mesh, n, seed=seed)
    pts = np.asarray(pts)
    welded = mesh.copy()
    welded.merge_vertices()  # some meshes are triangle soups: weld them to find closed bodies
    bodies = [b for m in (mesh, welded) for b in m.split(only_watertight=False) if b.is_watertight]
    if len(bodies) < 2:
        return pts
    nrm = mesh.face_normals[faces]

    def inside(q):
        return np.any([b.contains(q) for b in bodies], axis=0)

    interior = inside(pts + 5e-4 * nrm) & inside(pts - 5e-4 * nrm)
    return pts[~interior]


def fit(reference: Path, name: str, steps: int = 200, seed: int = 0, verbose: bool = True):
    import trimesh
    from scipy.spatial import cKDTree

    mesh_file, scale, prims = FITS[name]
    mesh = trimesh.load(reference / mesh_file, force="mesh")
    mesh.apply_scale(scale)
    rng = np.random.default_rng(seed)
    # dense samples (about 0.7 mm apart) for nearest-point distances, a subset for the fit
    target = _outer_samples(mesh, int(min(4e5, max(8000, mesh.area / 0.7e-3**2))), seed)
    tree = cKDTree(target)
    tgt = torch.tensor(target[rng.permutation(len(target))[:8000]])

    centres = torch.tensor([p[2] for p in prims], dtype=torch.float64, requires_grad=True)
    dims0 = [list(p[3]) + [0.0] * (3 - len(p[3])) for p in prims]
    log_dims = torch.tensor(np.log(np.maximum(np.array(dims0), 1e-9)), requires_grad=True)
    dim_used = torch.tensor([[1.0] * len(p[3]) + [0.0] * (3 - len(p[3])) for p in prims], dtype=torch.float64)
    rots = torch.tensor(np.stack([rpy_matrix(_AXIS[p[1]]) for p in prims]))
    kinds = torch.tensor([_KIND[p[0]] for p in prims])
    unit = [torch.tensor(_unit_samples(p[0], 1500, rng)) for p in prims]
    opt = torch.optim.Adam([centres, log_dims], lr=3e-4)

    def dims_of():
        return torch.exp(log_dims) * dim_used

    def surface():
        out = []
        d = dims_of()
        for i, p in enumerate(prims):
            u = unit[i]
            if p[0] == "sphere":
                loc = u * d[i, 0]
            elif p[0] == "cylinder":
                loc = torch.stack([u[:, 0] * d[i, 0], u[:, 1] * d[i, 0], u[:, 2] * d[i, 1]], 1)
            else:
                loc = u * d[i]
            out.append(loc @ rots[i].T + centres[i])
        return out

    def union_sdf(points):
        local = (points[None] - centres[:, None]) @ rots  # (M, N, 3) = Rᵀ(p − c)
        return local_signed_distance(kinds, dims_of(), local)  # (M, N)

    for step in range(steps + 1):
        surf = surface()
        pts = torch.cat(surf)
        with torch.no_grad():
            sd_self = union_sdf(pts)
            owner = torch.cat([torch.full((len(s),), i) for i, s in enumerate(surf)])
            sd_self[owner, torch.arange(len(pts))] = 1.0
            exposed = (sd_self > -2e-4).all(0)
            _, nn = tree.query(pts.detach().numpy())
        rev = (pts[exposed] - torch.as_tensor(target[nn])[exposed]).norm(dim=1)
        fwd = union_sdf(tgt).min(0).values.abs()
        loss = fwd.mean() + rev.mean()
        if step == steps:
            break
        opt.zero_grad()
        loss.backward()
        opt.step()

    within = float((rev < 5e-3).double().mean())
    result = []
    for i, p in enumerate(prims):
        d = dims_of()[i, : len(p[3])].tolist()
        result.append((p[0], p[1], [round(v, 4) for v in centres[i].tolist()], [round(v, 4) for v in d]))
    if verbose:
        print(f"{name}: mesh→prims mean {fwd.mean() * 1e3:.2f} mm, prims→mesh mean {rev.mean() * 1e3:.2f} mm, "
              f"p95 {np.percentile(rev.detach().numpy(), 95) * 1e3:.2f} mm, within 5 mm {within:.3f}")
        for kind, axis, c, d in result:
            print(f"    {kind:8s} axis={axis}  centre={c}  dims={d}")
    return result, within


def main(argv=None):
    torch.set_num_threads(1)
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("reference", type=Path, help="folder holding the real shadow_hand_right.urdf and meshes/")
    parser.add_argument("--links", nargs="*", default=list(FITS), help=f"fits to run (default: {' '.join(FITS)})")
    parser.add_argument("--steps", type=int, default=200)
    args = parser.parse_args(argv)
    for name in args.links:
        fit(args.reference, name, steps=args.steps)


if __name__ == "__main__":
    main()
