"""Maintainer tool: measure the real Inspire RH56 and fit this plugin's primitives to it.

Not installed with cmt. It reads the third-party reference hand (dex-urdf's
``inspire_hand_right.urdf`` and its meshes), which the project does not ship, and prints
numbers to be written by hand into the tables of ``build_urdf.py`` (beside it)::

    python tools/inspire/fit_primitives.py ../shared/reference/hands/inspire_hand

What it measures, all in the reference's link frames (metres):

- **primitives**: for every link, a few boxes / cylinders / spheres fitted to the link's
  real collision mesh (the palm, whose reference collision is itself a handful of coarse
  boxes, is fitted to the outer envelope of its visual mesh instead). The fit minimises,
  by gradient descent on centres, rotations and sizes, the mean squared distance from the
  primitives' exposed surface to the mesh plus the mean squared distance from the mesh to
  the primitives' surface (so the primitives neither bulge out nor leave parts uncovered).
  The finger intermediate links are fitted as two groups, one each side of the split plane
  (see ``build_urdf.SPLIT_FRACTION``), so each half can live on its own link; the palm's
  wrist flange and wrist primitives go to the added ``wrist_mount`` link.
- **fingertip pads**: on each distal link, the point of the mesh met by a ray cast from the
  link's axis, 8 mm short of the tip, in the direction the pad faces when the finger flexes
  (ẑ × tip direction, the joints turning about +z).

Prints Python literals; the fit statistics go to stderr.
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

#: distance (m) from the tip end back to the pad centre along the finger
PAD_SETBACK = 0.008


# ----------------------------------------------------------------------------- fitting
@dataclass
class Seed:
    """Initial guess of one primitive: the bounding box of the target points inside
    ``region`` (``{axis: (lo, hi)}``, group frame, mm).

    ``bound = (axis, value, sign)`` keeps the primitive on one side of a plane
    (``sign * (x[axis] - value) <= 0``, mm), used for the two halves of a split link.
    """

    kind: str
    link: str
    region: dict
    bound: tuple[int, float, float] | None = None
    cyl_axis: int = 2  #: for cylinders: which group axis the cylinder's z starts along


def _y(lo, hi):
    return {1: (lo, hi)}


def _x(lo, hi):
    return {0: (lo, hi)}


def _rodrigues(w):
    import torch

    th = w.norm(dim=-1, keepdim=True).clamp_min(1e-9)
    k = w / th
    zero = torch.zeros_like(k[:, 0])
    K = torch.stack(
        [zero, -k[:, 2], k[:, 1], k[:, 2], zero, -k[:, 0], -k[:, 1], k[:, 0], zero], -1
    ).reshape(-1, 3, 3)
    eye = torch.eye(3, dtype=w.dtype).expand_as(K)
    s, c = torch.sin(th)[..., None], torch.cos(th)[..., None]
    return eye + s * K + (1 - c) * (K @ K)


class PrimitiveGroup:
    """M primitives fitted jointly to one target surface (mm, group frame)."""

    CODES = {"box": 0, "sphere": 1, "cylinder": 2}

    def __init__(self, seeds: list[Seed], target: np.ndarray):
        import torch

        self.seeds = seeds
        kinds, centres, rots, dims = [], [], [], []
        for s in seeds:
            inside = np.ones(len(target), dtype=bool)
            for axis, (lo, hi) in s.region.items():
                inside &= (target[:, axis] >= lo) & (target[:, axis] <= hi)
            sel = target[inside]
            if len(sel) < 10:
                raise ValueError(f"seed {s} selects too few target points")
            mn, mx = sel.min(0), sel.max(0)
            c, e = (mn + mx) / 2, np.maximum(mx - mn, 1.0)
            rot = np.zeros(3)
            if s.kind == "box":
                d = e
            elif s.kind == "cylinder":
                if s.cyl_axis == 0:
                    rot = np.array([0, math.pi / 2, 0])
                elif s.cyl_axis == 1:
                    rot = np.array([math.pi / 2, 0, 0])
                others = [i for i in range(3) if i != s.cyl_axis]
                d = np.array([min(e[others]) / 2, e[s.cyl_axis], 1.0])
            else:
                d = np.array([min(e) / 2, 1.0, 1.0])
            kinds.append(self.CODES[s.kind])
            centres.append(c)
            rots.append(rot)
            dims.append(d)
        f64 = torch.float64
        self.kinds = torch.tensor(kinds)
        self.c = torch.tensor(np.array(centres), dtype=f64, requires_grad=True)
        self.w = torch.tensor(np.array(rots) + 1e-4, dtype=f64, requires_grad=True)
        self.ld = torch.tensor(np.log(np.array(dims)), dtype=f64, requires_grad=True)
        b = [(s.bound or (0, 0.0, 0.0)) for s in seeds]
        self.b_axis = torch.tensor([x[0] for x in b])
        self.b_val = torch.tensor([x[1] for x in b], dtype=f64)
        self.b_sign = torch.tensor([x[2] for x in b], dtype=f64)

    # -- geometry
    def dims(self):
        import torch

        d = self.ld.exp()
        is_box = (self.kinds == 0)[:, None]
        keep = torch.tensor([[1, 0, 0]], dtype=d.dtype).expand_as(d).clone()
        keep[self.kinds == 2, 1] = 1  # cylinder: radius, length
        return torch.where(is_box, d, d * keep)

    def rotations(self):
        return _rodrigues(self.w)

    def areas(self) -> np.ndarray:
        d = self.dims().detach().numpy()
        out = []
        for k, (a, b, c) in zip(self.kinds.tolist(), d):
            out.append(2 * (a * b + b * c + a * c) if k == 0 else 4 * math.pi * a * a if k == 1 else 2 * math.pi * a * (a + b))
        return np.array(out)

    def sample(self, n: int, rng: np.random.Generator):
        """(M, n, 3) points on every primitive (group frame), differentiable in the params."""
        import torch

        f64 = torch.float64
        M = len(self.seeds)
        d = self.dims()
        dn = d.detach().numpy()
        face = np.zeros((M, n), dtype=np.int64)
        side = np.zeros((M, n), dtype=bool)
        for m in range(M):
            a, b, c = dn[m]
            areas = np.array([b * c, b * c, a * c, a * c, a * b, a * b]) + 1e-9
            face[m] = rng.choice(6, size=n, p=areas / areas.sum())
            s_area, c_area = 2 * math.pi * a * b, 2 * math.pi * a * a
            side[m] = rng.uniform(size=n) < s_area / (s_area + c_area + 1e-12)
        uv = torch.tensor(rng.uniform(-1, 1, size=(M, n, 3)), dtype=f64)
        onehot = torch.nn.functional.one_hot(torch.tensor(face // 2), 3).to(f64)
        sign = torch.tensor(np.where(face % 2 == 0, 1.0, -1.0), dtype=f64)[..., None]
        box = (uv * (1 - onehot) + onehot * sign) * d[:, None, :] / 2
        r, L = d[:, None, 0], d[:, None, 1]
        t = torch.tensor(rng.uniform(0, 2 * math.pi, size=(M, n)), dtype=f64)
        rad = torch.where(torch.tensor(side), r, r * torch.tensor(np.sqrt(rng.uniform(size=(M, n))), dtype=f64))
        z = torch.where(torch.tensor(side), uv[..., 2] * L / 2, sign[..., 0] * L / 2)
        cyl = torch.stack([rad * torch.cos(t), rad * torch.sin(t), z], -1)
        g = torch.tensor(rng.normal(size=(M, n, 3)), dtype=f64)
        sph = g / g.norm(dim=-1, keepdim=True) * r[..., None]
        k = self.kinds[:, None, None]
        local = torch.where(k == 0, box, torch.where(k == 2, cyl, sph))
        return local @ self.rotations().transpose(1, 2) + self.c[:, None, :]

    def sdf(self, pts):
        """pts (N, 3) → (M, N) signed distance to every primitive."""
        import torch

        local = torch.einsum("mji,mnj->mni", self.rotations(), pts[None] - self.c[:, None, :])
        return _local_sdf(self.kinds, self.dims(), local)

    def exposed(self, pts, owner):
        """Mask of points (N, 3) not buried in another primitive than their owner (N,)."""
        import torch

        with torch.no_grad():
            sd = self.sdf(pts)
            sd[owner, torch.arange(len(owner))] = float("inf")
            return sd.min(0).values > -0.1

    # -- optimisation
    def fit(self, target: np.ndarray, iters: int = 800, n: int = 200, seed: int = 0, w_cover: float = 1.0):
        """Adam on centres, rotations and log-sizes; target: (T, 3) dense surface samples (mm)."""
        import torch

        rng = np.random.default_rng(seed)
        field = DistanceField(target)
        opt = torch.optim.Adam([self.c, self.w, self.ld], lr=0.05)
        sched = torch.optim.lr_scheduler.MultiStepLR(opt, [int(iters * 0.6), int(iters * 0.85)], 0.3)
        M = len(self.seeds)
        owner = torch.arange(M)[:, None].expand(M, n).reshape(-1)
        for _ in range(iters):
            opt.zero_grad()
            pts = self.sample(n, rng)  # (M, n, 3)
            a = self.areas()
            area_w = torch.tensor(a / a.sum())[:, None].expand(M, n).reshape(-1)
            flat = pts.reshape(-1, 3)
            w = area_w * self.exposed(flat, owner)
            prec = (field(flat) ** 2 * w).sum() / w.sum().clamp_min(1e-9)
            sub = torch.as_tensor(target[rng.integers(0, len(target), 1500)])
            cover = (self.sdf(sub).min(0).values ** 2).mean()
            coord = pts.gather(2, self.b_axis[:, None, None].expand(M, n, 1))[..., 0]
            bound = (torch.relu(self.b_sign[:, None] * (coord - self.b_val[:, None])) ** 2).mean()
            (prec + w_cover * cover + 10 * bound).backward()
            opt.step()
            sched.step()
        return self

    # -- results
    def statistics(self, mesh, target: np.ndarray, total: int = 6000, seed: int = 1) -> dict:
        """Fit quality in mm: primitive → mesh (exposed surface) and mesh → primitives."""
        import torch
        import trimesh

        rng = np.random.default_rng(seed)
        with torch.no_grad():
            pts = self.sample(total, rng)
            M = len(self.seeds)
            a = self.areas()
            keep = [torch.arange(int(round(total * a[m] / a.sum()))) for m in range(M)]
            flat = torch.cat([pts[m, keep[m]] for m in range(M)])
            owner = torch.cat([torch.full((len(keep[m]),), m) for m in range(M)])
            flat = flat[self.exposed(flat, owner)].numpy()
            sub = target[rng.choice(len(target), min(6000, len(target)), replace=False)]
            cover = self.sdf(torch.as_tensor(sub)).min(0).values.abs().numpy()
        _, dist, _ = trimesh.proximity.closest_point(mesh, flat)
        return {
            "prim_to_mesh_mean": round(float(dist.mean()), 2),
            "prim_to_mesh_p95": round(float(np.percentile(dist, 95)), 2),
            "prim_within_5mm": round(float((dist < 5).mean()), 4),
            "mesh_to_prim_mean": round(float(cover.mean()), 2),
            "mesh_to_prim_p95": round(float(np.percentile(cover, 95)), 2),
        }

    def export(self) -> list[tuple]:
        """[(link, kind, xyz mm, rpy rad, dims mm)] in the GROUP frame."""
        from scipy.spatial.transform import Rotation

        out = []
        R = self.rotations().detach().numpy()
        d = self.dims().detach().numpy()
        c = self.c.detach().numpy()
        for m, s in enumerate(self.seeds):
            rot = R[m]
            if s.kind == "cylinder":  # only the axis matters: take the shortest turn from z to it
                axis = rot[:, 2]
                turn = np.cross([0.0, 0.0, 1.0], axis)
                angle = math.atan2(np.linalg.norm(turn), axis[2])
                turn = turn / max(np.linalg.norm(turn), 1e-12) * angle
                rot = Rotation.from_rotvec(turn).as_matrix()
            elif s.kind == "sphere":
                rot = np.eye(3)
            rpy = Rotation.from_matrix(rot).as_euler("xyz")
            dims = tuple(d[m]) if s.kind == "box" else (d[m, 0], d[m, 1]) if s.kind == "cylinder" else (d[m, 0],)
            out.append((s.link, s.kind, tuple(c[m]), tuple(rpy), dims))
        return out


class DistanceField:
    """Unsigned distance (mm) to a sampled surface on a grid (at most ``max_cells`` cells,
    no finer than 0.5 mm), trilinear and differentiable."""

    def __init__(self, target: np.ndarray, margin: float = 6.0, max_cells: int = 400_000):
        import torch
        from scipy.spatial import cKDTree

        self.lo = target.min(0) - margin
        hi = target.max(0) + margin
        spacing = max(0.5, float(np.prod(hi - self.lo) / max_cells) ** (1 / 3))
        self.shape = np.ceil((hi - self.lo) / spacing).astype(int) + 1
        self.spacing = spacing
        axes = [self.lo[i] + spacing * np.arange(self.shape[i]) for i in range(3)]
        grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
        dist, _ = cKDTree(target).query(grid)
        # grid_sample wants (N, C, D, H, W) with x indexing W: store as [z, y, x]
        vol = dist.reshape(*self.shape).transpose(2, 1, 0)
        self.vol = torch.as_tensor(np.ascontiguousarray(vol))[None, None]

    def __call__(self, pts):
        import torch

        hi = torch.as_tensor(self.lo + self.spacing * (self.shape - 1))
        lo = torch.as_tensor(self.lo)
        g = 2 * (pts - lo) / (hi - lo) - 1  # x, y, z in [-1, 1]
        out = torch.nn.functional.grid_sample(self.vol, g[None, None, None], align_corners=True, padding_mode="border")
        return out.reshape(-1)


def _local_sdf(kinds, dims, p):
    """Signed distance of primitive-frame points p (M, N, 3) (box / sphere / cylinder)."""
    import torch

    d = dims[:, None, :]
    q = p.abs() - 0.5 * d
    box = q.clamp_min(0).norm(dim=-1) + q.max(dim=-1).values.clamp_max(0)
    sph = p.norm(dim=-1) - d[..., 0]
    qq = torch.stack([p[..., :2].norm(dim=-1) - d[..., 0], p[..., 2].abs() - 0.5 * d[..., 1]], -1)
    cyl = qq.clamp_min(0).norm(dim=-1) + qq.max(dim=-1).values.clamp_max(0)
    k = kinds[:, None]
    return torch.where(k == 0, box, torch.where(k == 2, cyl, sph))


# ----------------------------------------------------------------------------- targets
def outer_envelope(mesh, spacing: float = 0.8, directions: int = 96, seed: int = 0) -> np.ndarray:
    """Points of a (visual, not watertight, with inner parts) mesh seen from outside.

    Casts parallel rays on a grid of ``spacing`` (mesh units) from ``directions`` directions
    and keeps the first hits, then thins them to one point per ``spacing`` cell.
    """
    i = np.arange(directions) + 0.5
    phi = np.arccos(1 - 2 * i / directions)
    theta = math.pi * (1 + 5**0.5) * i
    dirs = np.stack([np.cos(theta) * np.sin(phi), np.sin(theta) * np.sin(phi), np.cos(phi)], -1)
    centre = mesh.bounds.mean(0)
    radius = np.linalg.norm(mesh.bounds[1] - mesh.bounds[0]) / 2 + 1.0
    hits = []
    for d in dirs:
        a = np.cross(d, [1.0, 0, 0] if abs(d[0]) < 0.9 else [0, 1.0, 0])
        a /= np.linalg.norm(a)
        b = np.cross(d, a)
        g = np.arange(-radius, radius, spacing)
        u, v = np.meshgrid(g, g)
        origins = centre - d * radius + u.reshape(-1, 1) * a + v.reshape(-1, 1) * b
        loc, _, _ = mesh.ray.intersects_location(origins, np.broadcast_to(d, origins.shape), multiple_hits=False)
        hits.append(loc)
    pts = np.concatenate(hits)
    _, first = np.unique(np.floor(pts / spacing).astype(np.int64), axis=0, return_index=True)
    return pts[np.sort(first)]


def pad_point(mesh, setback: float) -> np.ndarray:
    """Fingertip pad of a distal link mesh (link frame, mesh units); see module docstring."""
    v = mesh.vertices
    far = v[np.argmax(np.linalg.norm(v[:, :2], axis=1))]
    d = np.array([far[0], far[1], 0.0])
    length = np.linalg.norm(d)
    d /= length
    normal = np.cross([0.0, 0.0, 1.0], d)
    z_mid = 0.5 * (v[:, 2].min() + v[:, 2].max())
    origin = d * (length - setback) + np.array([0.0, 0.0, z_mid])
    loc, _, _ = mesh.ray.intersects_location(origin[None], normal[None], multiple_hits=False)
    if len(loc) != 1:
        raise RuntimeError("pad ray missed the mesh")
    return loc[0]


# ----------------------------------------------------------------------------- the hand
def _groups(split: dict[str, float]):
    """(group name, mesh file, seeds) — the primitive layout of every link (mm)."""
    prox = [
        Seed("box", "finger_proximal", _y(-11, 37)),
        Seed("cylinder", "finger_proximal", _y(-11, -3)),
        Seed("cylinder", "finger_proximal", _y(29, 37)),
    ]

    def intermediate(finger, y_split, top):
        o = 1.5  # overlap across the split plane, mm
        return [
            Seed("cylinder", f"{finger}_intermediate", _y(-9, 2), bound=(1, y_split + o, 1)),
            Seed("box", f"{finger}_intermediate", _y(0, y_split), bound=(1, y_split + o, 1)),
            Seed("box", f"{finger}_distal", _y(y_split, top - 6), bound=(1, y_split - o, -1)),
            Seed("cylinder", f"{finger}_distal", _y(top - 9, top), bound=(1, y_split - o, -1)),
        ]

    return [
        ("finger_proximal", "right_index_proximal", prox),
        ("index_intermediate", "right_index_intermediate", intermediate("index", split["index"], 45.2)),
        ("middle_intermediate", "right_middle_intermediate", intermediate("middle", split["middle"], 48.7)),
        ("pinky_intermediate", "right_pinky_intermediate", intermediate("pinky", split["pinky"], 37.5)),
        ("thumb_proximal_base", "right_thumb_proximal_base", [
            Seed("box", "thumb_proximal_base", _x(-16, -3)),
            Seed("box", "thumb_proximal_base", _x(-3, 7)),
        ]),
        ("thumb_proximal", "right_thumb_proximal", [
            Seed("box", "thumb_proximal", _x(-5, 25)),
            Seed("box", "thumb_proximal", _x(25, 61)),
        ]),
        ("thumb_intermediate", "right_thumb_intermediate", [
            Seed("box", "thumb_intermediate", _x(-13, 27)),
            Seed("cylinder", "thumb_intermediate", _x(15, 27)),
        ]),
        ("thumb_distal", "right_thumb_distal", [
            Seed("box", "thumb_distal", _x(-6, 23)),
            Seed("cylinder", "thumb_distal", _x(12, 23)),
        ]),
    ]


def to_link_frames(results: dict, split: dict[str, float]) -> dict[str, list]:
    """Group-frame primitives (mm) → {link: [(kind, xyz m, rpy, dims m)]} in each link's frame.

    The distal halves of the finger intermediate links were fitted in the intermediate
    link's frame; their link sits ``split`` mm further along y.
    """
    out: dict[str, list] = {}
    for prims in results.values():
        for link, kind, xyz, rpy, dims in prims:
            finger = link.split("_")[0]
            shift = split[finger] if link.endswith("_distal") and finger in split else 0.0
            xyz = (xyz[0], xyz[1] - shift, xyz[2])
            out.setdefault(link, []).append((kind, tuple(v / 1000 for v in xyz), tuple(rpy), tuple(v / 1000 for v in dims)))
    return out


def _literal(kind, xyz, rpy, dims) -> str:
    f = lambda t, k: "(" + ", ".join(f"{round(v, k) + 0.0:.{k}f}" for v in t) + ")"  # + 0.0: no "-0.000"
    if kind == "box":
        return f"Box({f(xyz, 4)}, {f(rpy, 3)}, size={f(dims, 4)})"
    if kind == "cylinder":
        return f"Cylinder({f(xyz, 4)}, {f(rpy, 3)}, radius={dims[0]:.4f}, length={dims[1]:.4f})"
    return f"Sphere({f(xyz, 4)}, radius={dims[0]:.4f})"


def main(argv=None) -> int:
    import torch
    import trimesh

    torch.set_num_threads(1)  # tiny tensors: threads only add overhead
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("reference", type=Path, help="folder holding inspire_hand_right.urdf and meshes/")
    ap.add_argument("--iters", type=int, default=800)
    args = ap.parse_args(argv)
    torch.manual_seed(0)
    here = Path(__file__).resolve().parent
    sys.path.insert(0, str(here))
    import build_urdf  # noqa: E402  (the split fraction lives with the tables)

    meshes = args.reference / "meshes"

    def load(name, folder="collision", ext="obj"):
        m = trimesh.load(meshes / folder / f"{name}.{ext}", force="mesh")
        m.apply_scale(1000.0)
        return m

    # split planes: a fraction of each intermediate link's length (to its tip end)
    split = {}
    for finger in ("index", "middle", "pinky"):
        top = load(f"right_{finger}_intermediate").vertices[:, 1].max()
        split[finger] = round(float(build_urdf.SPLIT_FRACTION * top), 1)
    print(f"SPLIT_MM = {split!r}")

    results = {}
    for name, mesh_name, seeds in _groups(split):
        mesh = load(mesh_name)
        target = mesh.sample(40_000, seed=0)
        group = PrimitiveGroup(seeds, target).fit(target, iters=args.iters)
        print(f"# {name}: {group.statistics(mesh, target)}", file=sys.stderr)
        results[name] = group.export()

    palm = load("right_base_link", "visual", "glb")
    env = outer_envelope(palm)
    seeds = [
        Seed("cylinder", "wrist_mount", _y(-30, 0), cyl_axis=1),  # wrist flange
        Seed("box", "wrist_mount", _y(-50, -30)),  # wrist
        Seed("box", "hand_base_link", _y(-128, -50)),  # palm body
        Seed("box", "hand_base_link", _y(-142, -127)),  # finger mounts
        Seed("box", "hand_base_link", {0: (-21, -9), 1: (-126, -52)}),  # palm cover
    ]
    group = PrimitiveGroup(seeds, env).fit(env, iters=args.iters)
    print(f"# hand_base_link (vs visual mesh): {group.statistics(palm, env)}", file=sys.stderr)
    results["hand_base_link"] = group.export()

    print("GEOMETRY = {")
    for link, prims in to_link_frames(results, split).items():
        print(f"    {link!r}: (")
        for kind, xyz, rpy, dims in prims:
            print(f"        {_literal(kind, xyz, rpy, dims)},")
        print("    ),")
    print("}")
    pads = {}
    for finger, mesh_name in [("thumb", "right_thumb_distal"), ("index", "right_index_intermediate"),
                              ("middle", "right_middle_intermediate"), ("pinky", "right_pinky_intermediate")]:
        pads[finger] = tuple(round(float(v) / 1000, 5) for v in pad_point(load(mesh_name), PAD_SETBACK * 1000))
    print(f"PADS = {pads!r}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
