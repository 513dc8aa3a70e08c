"""``cmt maps``: the contact, part and direction maps of each grasp in a grasp file."""

from __future__ import annotations

from ._common import add_parser


def register(sub) -> None:
    p = add_parser(
        sub,
        "maps",
        "compute the three object-centric maps of every grasp in a grasp file",
        "cmt maps --grasps mug_shadow.json --out mug_maps.npz",
    )
    p.add_argument("--grasps", required=True, help="grasp file (DESIGN.md §8); its object mesh is used")
    p.add_argument("--out", required=True, help="output .npz (points, normals, contact, part, direction)")
    p.add_argument("--points", type=int, default=2048, help="object points N (default 2048)")
    p.add_argument("--seed", type=int, default=0, help="seed of the object point sampling")
    p.add_argument("--device", default="cpu")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..maps.io import compute_grasp_file_maps, save_maps

    maps = compute_grasp_file_maps(args.grasps, n_points=args.points, seed=args.seed, device=args.device)
    save_maps(args.out, maps)
    c = maps["contact"]
    print(f"wrote {args.out}: {c.shape[0]} grasps x {c.shape[1]} points, hand {maps['hand']}, "
          f"mean points in contact (c > 0.5): {(c > 0.5).sum(1).float().mean():.1f}")
    return 0
