"""How closely can a hand reproduce another hand's contact map at all?

    python benchmarks/attainable_contact.py [--source shadowhand] [--targets inspire mano]
                                            [--starts 64] [--steps 400]

Recovery minimises the paper's energy, a proxy: this script minimises the quantity the
tests measure instead, the RMS error between the source grasp's contact map and the
target hand's (exact nearest hand point over all hand surface points, every step), plus
the hand's penetration into the object. It starts from the recovery's own starts (approach
fits, part-centre fits, the template's palm-aligned pose, their perturbations, each fitted
to the filter's part centres) and reports the lowest error it reaches next to what
:class:`~cmt_core.recovery.GraspRecovery` returns with its defaults. When the direct
minimum itself stays above a threshold, no recovery energy can reach it for that hand:
the gap is the hand's geometry and kinematics, not the optimiser.

The source grasp is the constructive grasp of ``--source`` on the 6 cm, 10 cm tall can
the tests use (``tests/test_recovery.py``), 1024 object points. One target with 64 starts
and 400 steps takes about 8 minutes on one CPU thread.
"""

from __future__ import annotations

import argparse
import time
import warnings

import torch

from across_hands import APPROACHES, OBJECTS, recover_across, source_grasp_maps  # same folder
from cmt_core import build_registry
from cmt_core.maps import maps_from_hand
from cmt_core.metrics import contact_error, evaluate_grasps
from cmt_core.objects.cloud import ObjectCloud
from cmt_core.recovery import GraspRecovery, RecoveryConfig
from cmt_core.recovery.energy import CM
from cmt_core.recovery.from_maps import build_targets
from cmt_core.recovery.init import fit_part_centres, palm_aligned_pose


def direct_minimum(hand, sdf, cloud, target_contact, starts, steps: int, lr: float = 3e-3, log_every: int = 50):
    """Minimise RMS contact error² + hand penetration (cm) from (S, 9 + D) starts.

    Returns the final poses and their contact errors (S,)."""
    x = starts.detach().clone().requires_grad_(True)
    opt = torch.optim.Adam([x], lr=lr)
    target = target_contact.expand(x.shape[0], -1)
    t0 = time.perf_counter()
    for step in range(steps):
        opt.zero_grad(set_to_none=True)
        state = hand.forward(x)
        got = maps_from_hand(hand, state, cloud.points, cloud.normals).contact
        mse = ((got - target) ** 2).mean(-1)
        pen = torch.relu(-sdf(state.surface_points)).sum(-1) * CM
        (100 * mse.sum() + pen.sum()).backward()
        opt.step()
        with torch.no_grad():
            x[:, 9:] = hand.clamp_joints(x[:, 9:])
        if log_every and (step % log_every == 0 or step == steps - 1):
            print(f"  step {step:4d}  {time.perf_counter() - t0:5.0f} s  lowest RMS {float(mse.detach().min().sqrt()):.3f}", flush=True)
    with torch.no_grad():
        final = hand.make_pose(*hand.split_pose(x.detach()))
        got = maps_from_hand(hand, hand.forward(final), cloud.points, cloud.normals).contact
    return final, contact_error(got, target_contact)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--source", default="shadowhand", help="hand whose constructive grasp gives the maps")
    ap.add_argument("--targets", nargs="*", default=None, help="hands to recover with (default: all others)")
    ap.add_argument("--starts", type=int, default=64, help="starting poses per target hand")
    ap.add_argument("--steps", type=int, default=400, help="Adam steps on the exact contact error")
    ap.add_argument("--seed", type=int, default=3)
    args = ap.parse_args()
    reg = build_registry()
    cloud = ObjectCloud.from_mesh(OBJECTS["can"](), 1024, seed=0)
    sdf = cloud.sdf("grid", resolution=64)
    source = reg.load_hand(args.source)
    source_pose, maps = source_grasp_maps(source, cloud, sdf, APPROACHES["side"])
    rows = []
    for name in args.targets or [n for n in reg.hand_names() if n != args.source]:
        hand = reg.load_hand(name)
        _, m = recover_across(source, source_pose, hand, cloud, sdf, maps,
                              RecoveryConfig.preset("paper", select_object_penetration=True))
        recovered = float(m.contact_error)
        start = palm_aligned_pose(source, source_pose, hand)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # parts the target lacks are reported by recovery
            targets, _ = build_targets(hand, cloud.points, cloud.normals, maps.contact, maps.part, maps.direction)
            wide = GraspRecovery(hand, RecoveryConfig(restarts=args.starts, init_rotation_noise=0.5, init_translation_noise=0.02))
            prepared = wide.prepare_targets(targets)
            starts = wide.initial_poses(prepared, start, torch.Generator().manual_seed(args.seed))
            rep = prepared.repeat(args.starts)
            starts = fit_part_centres(hand, starts, rep.part_centres, rep.part_valid, 30)
        print(f"{name}: recovery (defaults) {recovered:.3f}; direct minimisation from {args.starts} starts:")
        final, errors = direct_minimum(hand, sdf, cloud, maps.contact, starts, args.steps)
        best = int(errors.argmin())
        with torch.no_grad():
            m = evaluate_grasps(hand, hand.forward(final[best : best + 1]), cloud.points, sdf)
        rows.append((name, recovered, float(errors[best]), float(errors.median()), float(m.max_penetration_mm)))
    print(f"\n{args.source} can grasp -> {'hand':<10}{'recovery':>10}{'direct best':>13}{'direct median':>15}{'pen mm':>8}")
    for name, rec, best, med, pen in rows:
        print(f"{'':<26}{name:<10}{rec:>10.3f}{best:>13.3f}{med:>15.3f}{pen:>8.2f}")


if __name__ == "__main__":
    main()
