"""``cmt maps``: the contact, part and direction maps of each grasp in a grasp file."""

from __future__ import annotations

from ._common import add_parser, declare_outputs, print_json
from .checks import Checker, count, declare_checks


def register(sub) -> None:
    p = add_parser(
        sub,
        "maps",
        "compute the three object-centric maps of every grasp in a grasp file",
        "cmt maps --grasps cmt_core/assets/templates/mug_hold_handle_shadowhand.json --out out/mug_maps.npz",
    )
    p.add_argument("--grasps", required=True, help="grasp file (docs/grasp_file.md); its object mesh is used")
    p.add_argument("--out", required=True, help="output .npz (points, normals, contact, part, direction; docs/maps_file.md)")
    p.add_argument("--points", type=count(16), default=2048, help="object points N (default 2048)")
    p.add_argument("--seed", type=count(0), default=0, help="seed of the object point sampling")
    p.add_argument("--device", default="cpu")
    p.add_argument("--json", action="store_true", help="print what was written as JSON")
    p.set_defaults(func=run)
    declare_checks(p, check)
    declare_outputs(p, lambda a: ([a.out], []))


def check(args) -> None:
    c = Checker(args)
    c.grasps_to_use(args.grasps)
    c.device(args.device)


def run(args) -> int:
    from ..maps import compute_grasp_file_maps

    maps = compute_grasp_file_maps(args.grasps, n_points=args.points, seed=args.seed, device=args.device)
    maps.save(args.out)
    c = maps.contact
    hand = maps.info["hand"]
    in_contact = (c > 0.5).sum(1).float()
    if args.json:
        print_json({"out": str(args.out), "hand": hand, "grasps": int(c.shape[0]), "points": int(c.shape[1]),
                    "points_in_contact_mean": round(float(in_contact.mean()), 2),
                    "contact_mass_mean": round(float(c.float().mean()), 4)})
        return 0
    print(f"wrote {args.out}: {c.shape[0]} grasps x {c.shape[1]} points, hand {hand}, "
          f"mean points in contact (c > 0.5): {in_contact.mean():.1f}")
    return 0
