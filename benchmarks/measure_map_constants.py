"""Measurements behind the constants of the contact map and the robust filter.

    python benchmarks/measure_map_constants.py contact   # γ, σ of cmt_core/maps/contact.py
    python benchmarks/measure_map_constants.py filter    # τa, τb, ray angle of cmt_core/robust_filter.py

Both use real YCB meshes from ../shared/reference/objects/ycb (2048 points each) and
synthetic hand parts sampled like hand plugins sample their surfaces (spheres, capsules
and a palm box with 3-4 mm spacing), placed in contact with the object along its normal.
"""

from __future__ import annotations

import argparse
import math
import sys
import warnings
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from cmt_core.maps import compute_maps, aligned_distance  # noqa: E402
from cmt_core.objects.cloud import MeshWarning, ObjectCloud  # noqa: E402
from cmt_core.robust_filter import FilterConfig, robust_filter  # noqa: E402

YCB = ROOT.parent / "shared" / "reference" / "objects" / "ycb"
NAMES = ["003_cracker_box", "013_apple", "025_mug", "029_plate", "048_hammer", "037_scissors",
         "005_tomato_soup_can", "011_banana"]


def load_objects(names=NAMES):
    if not YCB.exists():
        raise SystemExit(f"needs the YCB meshes in {YCB}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MeshWarning)
        return {n: ObjectCloud.from_file(YCB / n / "nontextured.stl") for n in names}


def fibonacci_sphere(n: int) -> np.ndarray:
    i = np.arange(n) + 0.5
    phi = np.arccos(1 - 2 * i / n)
    th = math.pi * (1 + 5**0.5) * i
    return np.stack([np.cos(th) * np.sin(phi), np.sin(th) * np.sin(phi), np.cos(phi)], 1)


def capsule_points(radius: float, length: float, spacing: float) -> np.ndarray:
    """Surface samples of a capsule along local z, centred at the origin."""
    n_ring = max(6, int(round(2 * math.pi * radius / spacing)))
    n_len = max(1, int(round(length / spacing)))
    ang = np.linspace(0, 2 * math.pi, n_ring, endpoint=False)
    z = np.linspace(-length / 2, length / 2, n_len + 1)
    cyl = np.stack([np.repeat(np.cos(ang)[None], len(z), 0) * radius,
                    np.repeat(np.sin(ang)[None], len(z), 0) * radius,
                    np.repeat(z[:, None], n_ring, 1)], -1).reshape(-1, 3)
    cap = fibonacci_sphere(max(8, int(round(4 * math.pi * radius**2 / spacing**2)))) * radius
    caps = np.concatenate([cap[cap[:, 2] > 0] + [0, 0, length / 2], cap[cap[:, 2] <= 0] - [0, 0, length / 2]])
    return np.concatenate([cyl, caps])


def box_points(size, spacing: float) -> np.ndarray:
    import trimesh

    box = trimesh.creation.box(size)
    n = int(box.area / spacing**2)
    pts, _ = trimesh.sample.sample_surface_even(box, n, seed=0)
    return np.asarray(pts)


def random_rotation_about(normal: np.ndarray, rng) -> np.ndarray:
    """A rotation whose local z is perpendicular to ``normal`` and local x is ``normal``."""
    n = normal / np.linalg.norm(normal)
    t = np.cross(n, rng.normal(size=3))
    t /= np.linalg.norm(t)
    return np.stack([n, np.cross(t, n), t], 1)  # columns: x = n, y, z = t


# ----------------------------------------------------------------------------- contact
def measure_contact() -> None:
    objs = load_objects()
    rng = np.random.default_rng(0)
    radius = 0.010
    print("fingertip: sphere R = 10 mm; in contact = within ±2 mm of it; far = ≥ 2 cm from it")
    print(f"{'s':>5} {'P':>4} {'γ':>4} | {'D med':>6} {'D p90':>6} {'D max':>6} | {'c med':>5} {'c p90':>5} | far D min")
    for spacing in (0.002, 0.003, 0.004, 0.005):
        unit = fibonacci_sphere(int(round(4 * math.pi * radius**2 / spacing**2)))
        for gamma in (0.5, 1.0, 2.0):
            contact_d, far_d = [], []
            for oc in objs.values():
                pts, nrm = oc.points.double(), oc.normals.double()
                for _ in range(8):
                    i = int(rng.integers(len(pts)))
                    rot = torch.tensor(np.linalg.qr(rng.normal(size=(3, 3)))[0])
                    centre = pts[i] + radius * nrm[i]
                    hand = centre + torch.tensor(unit) @ rot * radius
                    dist, _ = aligned_distance(pts, nrm, hand[None], gamma=gamma)
                    dist = dist[0].numpy()
                    true = np.linalg.norm(pts.numpy() - centre.numpy(), axis=1) - radius
                    contact_d += list(dist[np.abs(true) <= 0.002])
                    far_d += list(dist[true >= 0.02])
            cd = np.array(contact_d)
            med, p90 = np.percentile(cd, 50), np.percentile(cd, 90)
            c = lambda v: math.exp(-((v / 0.01) ** 2))  # noqa: E731
            print(f"{spacing*1e3:4.0f}mm {len(unit):4d} {gamma:4.1f} | {med*1e3:6.2f} {p90*1e3:6.2f} {cd.max()*1e3:6.1f} |"
                  f" {c(med):5.2f} {c(p90):5.2f} | {min(far_d)*1e3:.1f} mm")
    for k in (100, 183):
        print(f"sigmoid map with k = {k}/m: c(2.7 mm) = {1 - math.tanh(k * 0.0027 / 2):.2f}, "
              f"c(4.1 mm) = {1 - math.tanh(k * 0.0041 / 2):.2f}, c(20 mm) = {1 - math.tanh(k * 0.02 / 2):.3f}")


# ----------------------------------------------------------------------------- filter
PART_SHAPES = {  # part id: (kind, dims) ; a plausible human-sized hand
    0: ("box", (0.085, 0.085, 0.02)),  # palm
    3: ("capsule", (0.009, 0.012)),  # index distal
    6: ("capsule", (0.009, 0.014)),  # middle distal
    2: ("capsule", (0.0095, 0.02)),  # index middle
    15: ("capsule", (0.010, 0.014)),  # thumb distal
    14: ("capsule", (0.011, 0.025)),  # thumb middle
}


def synthetic_grasp(oc: ObjectCloud, rng, spacing: float = 0.0035):
    """Hand points (P, 3), labels (P,), true part centres (16, 3): parts touching the object."""
    pts, nrm = oc.points.numpy(), oc.normals.numpy()
    chosen: list[int] = []
    hand, labels = [], []
    centres = np.zeros((16, 3))
    for part, (kind, dims) in PART_SHAPES.items():
        for _ in range(200):  # a contact point ≥ 4 cm from the others
            i = int(rng.integers(len(pts)))
            if all(np.linalg.norm(pts[i] - pts[j]) > 0.04 for j in chosen):
                break
        chosen.append(i)
        rot = random_rotation_about(nrm[i], rng)
        if kind == "box":
            local = box_points(dims, spacing)
            offset = dims[2] / 2
            rot = np.stack([rot[:, 1], rot[:, 2], rot[:, 0]], 1)  # box z along the normal
        else:
            local = capsule_points(dims[0], dims[1], spacing)
            offset = dims[0]
        world = local @ rot.T + pts[i] + offset * nrm[i]
        hand.append(world)
        labels.append(np.full(len(world), part))
        centres[part] = world.mean(0)
    return np.concatenate(hand), np.concatenate(labels), centres


def corrupt(maps, hand_labels, rng, *, direction_noise_deg=0.0, random_fraction=0.0, label_fraction=0.0):
    d = maps.direction[0].clone()
    p = maps.part[0].clone()
    n = len(d)
    if direction_noise_deg:
        axis = torch.nn.functional.normalize(torch.tensor(rng.normal(size=(n, 3))), dim=-1)
        axis = torch.nn.functional.normalize(axis - (axis * d).sum(-1, keepdim=True) * d, dim=-1)
        ang = torch.tensor(np.abs(rng.normal(size=n)) * math.radians(direction_noise_deg))
        d = torch.nn.functional.normalize(d * torch.cos(ang)[:, None] + axis * torch.sin(ang)[:, None], dim=-1)
    bad_dir = torch.tensor(rng.random(n) < random_fraction)
    d[bad_dir] = torch.nn.functional.normalize(torch.tensor(rng.normal(size=(int(bad_dir.sum()), 3))), dim=-1)
    present = np.unique(hand_labels)
    bad_label = torch.tensor(rng.random(n) < label_fraction)
    p[bad_label] = torch.tensor(rng.choice(present, int(bad_label.sum())))
    return d[None], p[None], bad_dir, bad_label


def measure_filter(trials: int = 6) -> None:
    objs = load_objects()
    rng = np.random.default_rng(1)
    loose = FilterConfig(tau_a=1.0, tau_b=1.0, max_angle_deg=180.0, min_inlier_fraction=0.0, iterations=1,
                         hypotheses=0)
    stats = {k: [] for k in ("mean_palm", "mean_fing", "max_palm", "max_fing")}
    rows = []
    for name, oc in objs.items():
        for _ in range(trials):
            hand, labels, true_centres = synthetic_grasp(oc, rng)
            maps = compute_maps(oc.points.double(), oc.normals.double(), torch.tensor(hand)[None],
                                torch.tensor(labels))
            true = torch.tensor(true_centres)
            # exact maps, no rule active: distances of contact points to their part centre
            res = robust_filter(oc.points.double(), maps.part, maps.direction, maps.contact, config=loose)
            active = maps.contact[0] >= loose.min_contact
            for j in np.unique(labels):
                sel = active & (maps.part[0] == int(j))
                if sel.sum() < 2:
                    continue
                dist = (oc.points.double()[sel] - true[j]).norm(dim=-1)
                key = "palm" if j == 0 else "fing"
                stats[f"mean_{key}"].append(float(dist.mean()))
                stats[f"max_{key}"].append(float(dist.max()))
            err_exact = [float((res.part_centres[0, j] - true[j]).norm()) for j in np.unique(labels) if res.part_valid[0, j]]
            for scenario, kw in (
                ("exact", {}),
                ("10° noise", dict(direction_noise_deg=10)),
                ("30% random dirs", dict(random_fraction=0.3)),
                ("30% random + 10°", dict(random_fraction=0.3, direction_noise_deg=10)),
                ("10% wrong labels", dict(label_fraction=0.1)),
            ):
                d, p, bad_dir, bad_label = corrupt(maps, labels, rng, **kw)
                for cfg_name, cfg in (("paper rules only", FilterConfig(max_angle_deg=180.0, min_inlier_fraction=0.0,
                                                                         iterations=1, hypotheses=0)),
                                      ("default", FilterConfig())):
                    r = robust_filter(oc.points.double(), p, d, maps.contact, config=cfg)
                    errs = [float((r.part_centres[0, j] - true[j]).norm()) for j in np.unique(labels) if r.part_valid[0, j]]
                    act = (maps.contact[0] >= cfg.min_contact)
                    bad = (bad_dir | bad_label) & act
                    good = ~(bad_dir | bad_label) & act
                    rows.append(dict(scenario=scenario, cfg=cfg_name,
                                     err=np.median(errs) if errs else np.nan, err_max=max(errs) if errs else np.nan,
                                     valid=float(r.part_valid[0, np.unique(labels)].float().mean()),
                                     kept_good=float(r.reliable[0][good].float().mean()) if good.any() else np.nan,
                                     kept_bad=float(r.reliable[0][bad].float().mean()) if bad.any() else np.nan))
            # a part whose every direction is noise
            d = maps.direction.clone()
            sel = maps.part[0] == 3
            d[0, sel] = torch.nn.functional.normalize(torch.tensor(rng.normal(size=(int(sel.sum()), 3))), dim=-1)
            r = robust_filter(oc.points.double(), maps.part, d, maps.contact)
            rp = robust_filter(oc.points.double(), maps.part, d, maps.contact,
                               config=FilterConfig(max_angle_deg=180.0, min_inlier_fraction=0.0, iterations=1, hypotheses=0))
            rows.append(dict(scenario="one part all-noise", cfg="default", dropped=float(~r.part_valid[0, 3])))
            rows.append(dict(scenario="one part all-noise", cfg="paper rules only", dropped=float(~rp.part_valid[0, 3]),
                             mean_dist=float(rp.mean_distance[0, 3])))
    print("exact maps, contact ≥ 0.5: distance of points to their true part centre (m)")
    for k, v in stats.items():
        v = np.array(v)
        print(f"  {k:10s} median {np.median(v):.4f}  p95 {np.percentile(v, 95):.4f}  max {v.max():.4f}")
    import collections

    groups = collections.defaultdict(list)
    for r in rows:
        groups[(r["scenario"], r["cfg"])].append(r)
    print(f"\n{'scenario':22s} {'rules':17s} {'centre err med/max (mm)':>24s} {'parts valid':>11s} {'kept good':>9s} {'kept bad':>8s}")
    for (sc, cfg), rs in groups.items():
        if sc == "one part all-noise":
            dropped = np.mean([r["dropped"] for r in rs])
            extra = ""
            if cfg == "paper rules only":
                md = np.array([r["mean_dist"] for r in rs])
                extra = f"  (its mean ‖x−Ĵ‖: median {np.median(md):.3f} m, min {md.min():.3f} m)"
            print(f"{sc:22s} {cfg:17s} dropped in {dropped*100:.0f}% of grasps{extra}")
            continue
        err = np.array([r["err"] for r in rs])
        emax = np.array([r["err_max"] for r in rs])
        bad = np.array([r["kept_bad"] for r in rs], dtype=float)
        kept_bad = f"{np.nanmean(bad):8.2f}" if np.isfinite(bad).any() else f"{'n/a':>8s}"
        print(f"{sc:22s} {cfg:17s} {np.nanmedian(err)*1e3:10.2f} / {np.nanmax(emax)*1e3:8.2f}"
              f" {np.mean([r['valid'] for r in rs]):11.2f} {np.nanmean([r['kept_good'] for r in rs]):9.2f}"
              f" {kept_bad}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("what", choices=["contact", "filter"])
    parser.add_argument("--trials", type=int, default=6, help="grasps per object (filter)")
    args = parser.parse_args()
    torch.set_grad_enabled(False)
    if args.what == "contact":
        measure_contact()
    else:
        measure_filter(args.trials)


if __name__ == "__main__":
    main()
