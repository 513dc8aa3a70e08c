"""How well grasps of one hand transfer to others through the maps, grasp by grasp.

    OMP_NUM_THREADS=1 python benchmarks/across_hands.py [--source shadowhand]
        [--targets inspire mano] [--objects can thin_can box sphere] [--approaches side top]

For each object and approach, the source hand's constructive grasp gives contact, part and
direction maps (1024 object points); each target hand recovers a grasp from them with the
defaults (8 restarts, started partly from the source's palm) and the table prints the
contact error (per-point RMS against the source's map, 0-1 scale; the across-hands tests
ask for ≤ 0.1) and the deepest penetration (mm). The can/side row is the grasp of
``tests/test_recovery.py::test_across_hands``. Objects: ``can`` 6 cm × 10 cm cylinder,
``thin_can`` 4 cm × 12 cm, ``box`` 5 × 5 × 10 cm, ``sphere`` 7 cm. Approaches: ``side``
(palm towards −x, fingers round the long axis), ``top`` (palm down onto the top face),
``diagonal`` (45° between them).
"""

from __future__ import annotations

import argparse
import time
import warnings

import torch
import trimesh

from cmt_core import build_registry
from cmt_core.maps import maps_from_hand
from cmt_core.metrics import evaluate_grasps
from cmt_core.objects.cloud import ObjectCloud
from cmt_core.recovery import RecoveryConfig, constructive_grasp
from cmt_core.recovery.from_maps import recover_from_maps
from cmt_core.recovery.init import palm_aligned_pose

OBJECTS = {
    "can": lambda: trimesh.creation.cylinder(radius=0.03, height=0.10, sections=48),
    "thin_can": lambda: trimesh.creation.cylinder(radius=0.02, height=0.12, sections=48),
    "box": lambda: trimesh.creation.box((0.05, 0.05, 0.10)),
    "sphere": lambda: trimesh.creation.icosphere(subdivisions=3, radius=0.035),
}
#: direction from the palm towards the object
APPROACHES = {"side": (1.0, 0.0, 0.0), "top": (0.0, 0.0, -1.0), "diagonal": (0.7071, 0.0, -0.7071)}


def source_grasp_maps(source, cloud: ObjectCloud, sdf, approach) -> tuple[torch.Tensor, "object"]:
    """The source hand's constructive grasp (1, 9 + D) along ``approach`` and its maps."""
    pose = constructive_grasp(source, sdf, cloud.points, torch.tensor([approach], dtype=torch.float32))
    with torch.no_grad():
        maps = maps_from_hand(source, source.forward(pose), cloud.points, cloud.normals)
    return pose, maps


def recover_across(source, source_pose, hand, cloud: ObjectCloud, sdf, maps, config: RecoveryConfig):
    """Recover ``hand`` from the source grasp's maps, started partly from the source's palm;
    returns the recovery result and its metrics against the source's contact map."""
    start = palm_aligned_pose(source, source_pose, hand)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # parts the target lacks are reported, then mapped
        result = recover_from_maps(
            hand, sdf, cloud.points, cloud.normals, maps.contact, maps.part, maps.direction,
            config=config, init_poses=start,
        )
    with torch.no_grad():
        state = hand.forward(result.poses)
        got = maps_from_hand(hand, state, cloud.points, cloud.normals)
        metrics = evaluate_grasps(hand, state, cloud.points, sdf, contact=got.contact, reference_contact=maps.contact)
    return result, metrics


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--source", default="shadowhand")
    ap.add_argument("--targets", nargs="*", default=["inspire", "mano"])
    ap.add_argument("--objects", nargs="*", default=list(OBJECTS), choices=list(OBJECTS))
    ap.add_argument("--approaches", nargs="*", default=["side", "top"], choices=list(APPROACHES))
    ap.add_argument("--restarts", type=int, default=RecoveryConfig.restarts)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    reg = build_registry()
    source = reg.load_hand(args.source)
    targets = {name: reg.load_hand(name) for name in args.targets}
    # the paper's energy: how closely a hand follows another's maps (the physics energy also
    # closes the hand, which moves the contact error by design)
    config = RecoveryConfig.preset("paper", restarts=args.restarts, seed=args.seed, select_object_penetration=True)
    head = "".join(f"{name + ' err':>14}{'pen mm':>8}" for name in targets)
    print(f"{args.source} grasp → (contact error, penetration), {args.restarts} restarts, seed {args.seed}")
    print(f"{'object':<10}{'approach':<10}{'contacts':>9}{head}{'s':>7}")
    for object_name in args.objects:
        cloud = ObjectCloud.from_mesh(OBJECTS[object_name](), 1024, seed=0)
        sdf = cloud.sdf("grid", resolution=64)
        for approach in args.approaches:
            t0 = time.perf_counter()
            pose, maps = source_grasp_maps(source, cloud, sdf, APPROACHES[approach])
            row = f"{object_name:<10}{approach:<10}{int((maps.contact > 0.5).sum()):>9}"
            for hand in targets.values():
                _, m = recover_across(source, pose, hand, cloud, sdf, maps, config)
                row += f"{float(m.contact_error):>14.3f}{float(m.max_penetration_mm):>8.2f}"
            print(f"{row}{time.perf_counter() - t0:>7.1f}", flush=True)


if __name__ == "__main__":
    main()
