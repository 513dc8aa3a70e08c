"""``cmt recover``: grasps for any hand from maps, whoever made them."""

from __future__ import annotations

from ._common import add_parser, declare_outputs, print_json
from .checks import MAX_NUM, MAX_NUM_WHY, Checker, count, declare_checks, positive
from .transfer import add_pair_candidates, add_recovery_steps, add_sim_check, check_sim_check, sim_check_of

#: the example of --help (tests run it as written, after `cmt maps` made the maps)
EXAMPLE = (
    "cmt maps --grasps cmt_core/assets/templates/mug_hold_handle_shadowhand.json --out out/mug_maps.npz\n"
    "  cmt recover --maps out/mug_maps.npz --object cmt_core/assets/templates/template_mug.ply --hand inspire "
    "--num 2 --out out/mug_recovered_inspire.json"
)


def register(sub) -> None:
    p = add_parser(
        sub,
        "recover",
        "recover grasps of a hand from contact (+ part + direction) maps on an object",
        EXAMPLE,
    )
    p.add_argument("--maps", required=True, help="maps .npz (from `cmt maps`, the model, or your own predictor)")
    p.add_argument("--object", required=True, help="object mesh or point cloud the maps lie on")
    p.add_argument("--hand", required=True, help="registered hand to recover (see `cmt hands`)")
    p.add_argument("--num", type=count(1, MAX_NUM, MAX_NUM_WHY), default=None, help="grasps to recover (default: one per map row)")
    p.add_argument("--out", required=True, help="output grasp file (.json)")
    p.add_argument("--scale", type=positive, default=1.0, help="scale applied to the object (0.001 for millimetres)")
    add_recovery_steps(p)
    p.add_argument("--restarts", type=count(1), default=8, help="restarts per grasp (default 8)")
    p.add_argument("--energy", choices=["physics", "paper"], default="physics",
                   help="recovery energy: 'physics' (default) or 'paper' (the paper's energy, restarts chosen by energy)")
    p.add_argument("--selection", choices=["learned", "physics", "energy", "sim"], default=None,
                   help="how restarts are ranked: 'learned' (penetration gate, then the hand's fitted selection "
                        "model; default, 'physics' for a hand without one), 'physics' (the gate, then energy), "
                        "'energy' (default with --energy paper) or 'sim' ('physics', then a short simulation of each "
                        "grasp's best restarts on the object's mesh keeps the one held most)")
    add_sim_check(p)
    add_pair_candidates(p)
    p.add_argument("--no-filter", action="store_true", help="skip the robust filter")
    p.add_argument("--seed", type=count(0), default=0)
    p.add_argument("--device", default="cpu")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)
    declare_checks(p, check)
    declare_outputs(p, lambda a: ([a.out], []))


def check(args) -> None:
    from ..maps import load_maps

    c = Checker(args)
    c.kind(args.maps, "--maps", "maps file", "maps file", "make one with `cmt maps --grasps FILE --out MAPS.npz`")
    load_maps(args.maps)  # shapes and values checked here, before the hand loads
    kind = c.object_file(args.object)
    check_sim_check(c, args, kind)
    c.hand(args.hand)
    c.device(args.device)
    c.num(args.num, "recover")


def run(args) -> int:
    from pathlib import Path

    import torch
    from scipy.spatial import cKDTree

    from ..grasp_file import GraspSet, save_grasp_file
    from ..maps import load_maps
    from ..objects.cloud import ObjectCloud
    from ..plugins import build_registry
    from ..recovery.config import RecoveryConfig
    from ..recovery.from_maps import build_targets
    from ..transfer.scoring import score_grasps
    from ..transfer.stages import recover_grasps

    given = load_maps(args.maps)
    hand = build_registry().load_hand(args.hand, device=args.device)
    cloud = ObjectCloud.from_file(args.object, given.num_points, scale=args.scale, seed=args.seed)
    if given.points is not None:
        # the maps' own points are authoritative; normals from the maps or the mesh
        pts = given.points
        nrm = given.normals if given.normals is not None else \
            cloud.normals.cpu()[torch.as_tensor(cKDTree(cloud.points.cpu().numpy()).query(pts.numpy())[1])]
    else:
        pts, nrm = cloud.points.cpu(), cloud.normals.cpu()
    rows = given.batch_size
    num = args.num or rows
    given = given[torch.arange(num) % rows]
    config = RecoveryConfig.preset(args.energy, steps=args.recovery_steps, restarts=args.restarts, seed=args.seed,
                                   pair_candidates=args.pair_candidates, progress=not args.no_progress)
    sdf = cloud.sdf("grid")
    targets, _ = build_targets(hand, pts, nrm, given, use_filter=not args.no_filter)
    rule = args.selection or ("learned" if args.energy == "physics" else "energy")
    chosen = recover_grasps(hand, targets, pts, nrm, sdf, config, num, 1, rule="physics" if rule == "sim" else rule)
    check = None
    if rule == "sim":
        from ..transfer.sim_check import check_by_simulation

        check = sim_check_of(args)
        chosen = check_by_simulation(build_registry(), hand, chosen, cloud.mesh, check, seed=args.seed + 1,
                                     progress=not args.no_progress)
    rows_metrics = score_grasps(hand, chosen.poses, pts, nrm, sdf, given.contact, info=chosen.info)
    out = Path(args.out)
    gs = GraspSet.from_poses(hand, chosen.poses, object_scale=args.scale, metrics=rows_metrics)
    gs.set_object(args.object, out)
    gs.extra["source_maps"] = str(args.maps)
    gs.extra["selection_rule"] = chosen.ranking.rule
    if check is not None:
        gs.extra["selection"] = "sim"
        gs.extra["sim_check"] = check.to_dict()
    gs.extra["pair_candidates"] = args.pair_candidates
    save_grasp_file(gs, out)
    ok = sum(bool(m["ok"]) for m in rows_metrics)
    err = torch.tensor([m["contact_error"] for m in rows_metrics], dtype=torch.float32).mean()
    mass = float(given.contact.mean(1).mean())
    pen = max(m["max_penetration_mm"] for m in rows_metrics)
    if args.json:
        print_json({"out": str(out), "hand": hand.name, "grasps": num, "ok": ok, "contact_error": float(err),
                    "contact_mass": mass, "penetration_mm_max": float(pen)})
        return 0
    print(f"wrote {out}: {num} {hand.name} grasps, {ok} ok; mean contact error {err:.3f} "
          f"(map mass {mass:.3f}), max penetration {pen:.2f} mm")
    return 0
