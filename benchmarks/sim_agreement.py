"""How often two simulators give the same verdict on the same grasps, and the geometry
backend's force bound that agrees best with physics.

    python benchmarks/sim_agreement.py GRASPS.json [GRASPS.json ...] [--preset cmt] [--trials 3]
        [--perturb 2] [--json]

evaluates every grasp of the files (plus ``--perturb`` perturbed copies of each: 4 mm, 0.05 rad
and 0.1 rad of noise on the root position, root rotation and joints, which breaks many of them) with ``sapien`` and ``geometry`` under one preset, and prints the share of
grasps where both agree, overall and per source, together with the agreement the geometry
backend would reach with other ``max_part_force`` bounds (read from its per-trial
``min_per_part_normal_force``, so one run gives the whole sweep).
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from cmt_core.sim.result import GraspResult

BOUNDS = (2.0, 4.0, 6.0, 8.0, 10.0, 12.0, 16.0, 24.0, 1e9)  #: N, bounds tried by the sweep


def agreement(a: list[GraspResult], b: list[GraspResult]) -> float | None:
    """Share of grasps (pairs without errors) where ``a`` and ``b`` give the same verdict."""
    pairs = [(x.success, y.success) for x, y in zip(a, b) if x.error is None and y.error is None]
    return float(np.mean([x == y for x, y in pairs])) if pairs else None


def geometry_verdicts(results: list[GraspResult], bound: float) -> list[bool]:
    """The geometry backend's verdicts had its ``max_part_force`` been ``bound`` (N)."""
    from cmt_core.sim.protocols import get_protocol

    out = []
    for r in results:
        need = r.extras.get("min_per_part_normal_force")
        if r.error is not None or need is None:
            out.append(False)
            continue
        pen_ok = bool(r.extras.get("penetration_ok", True))
        trials = [n is not None and n <= bound and pen_ok for n in need]
        p = r.parameters.get("protocol", {})
        proto = get_protocol(p.get("name", r.protocol), p.get("trials") if p.get("name") == "lift" else None)
        out.append(proto.verdict(trials))
    return out


def sweep(geometry: list[GraspResult], physics: list[GraspResult], bounds=BOUNDS) -> dict[float, float]:
    """Agreement with ``physics`` for each geometry force bound (N)."""
    truth = [r.success for r in physics]
    ok = [g.error is None and p.error is None for g, p in zip(geometry, physics)]
    out = {}
    for bound in bounds:
        v = geometry_verdicts(geometry, bound)
        out[bound] = float(np.mean([a == b for a, b, k in zip(v, truth, ok) if k])) if any(ok) else None
    return out


def _main(argv=None) -> int:
    import torch

    from cmt_core.sim.object_mesh import load_object_mesh
    from cmt_core.grasp_file import load_grasp_file
    from cmt_core.plugins import build_registry
    from cmt_core.testing.pinch import perturb_poses
    from cmt_core.sim.physics import get_preset

    ap = argparse.ArgumentParser(prog="python benchmarks/sim_agreement.py", description=__doc__.split("\n\n")[0])
    ap.add_argument("grasps", nargs="+")
    ap.add_argument("--preset", default="cmt")
    ap.add_argument("--trials", type=int, default=3, help="lift trials (default 3)")
    ap.add_argument("--perturb", type=int, default=2, help="perturbed copies per grasp (default 2)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    reg = build_registry()
    preset = get_preset(args.preset)
    proto = preset.make_protocol(args.trials if preset.protocol == "lift" else None)
    sims = {n: reg.load_simulator(n, **preset.object.options()) for n in ("sapien", "geometry")}
    rows, per_source = {"sapien": [], "geometry": []}, {}
    for path in args.grasps:
        gs = load_grasp_file(path)
        hand = reg.load_hand(gs.hand)
        poses = gs.poses(hand)
        mesh = load_object_mesh(gs)
        sets = {"given": poses}
        if args.perturb:
            sets["perturbed"] = torch.cat([
                perturb_poses(hand, poses[i : i + 1], args.perturb, translation=0.004, rotation=0.05, joints=0.1, seed=i)
                for i in range(poses.shape[0])
            ])
        for kind, batch in sets.items():
            got = {n: s.evaluate(hand, batch, mesh, protocol=proto) for n, s in sims.items()}
            for n in sims:
                rows[n].extend(got[n])
            key = f"{path}:{kind}"
            per_source[key] = {"grasps": batch.shape[0], "agreement": agreement(got["sapien"], got["geometry"]),
                               "sapien_sr": float(np.mean([r.success for r in got["sapien"]])),
                               "geometry_sr": float(np.mean([r.success for r in got["geometry"]]))}
            print(key, per_source[key], file=sys.stderr, flush=True)
    doc = {"preset": args.preset, "grasps": len(rows["sapien"]), "agreement": agreement(rows["sapien"], rows["geometry"]),
           "sweep_max_part_force": sweep(rows["geometry"], rows["sapien"]), "per_source": per_source}
    print(json.dumps(doc, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(_main())
