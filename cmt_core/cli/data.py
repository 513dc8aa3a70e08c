"""``cmt data``: build the training set (``build``), merge shards (``merge``), list profiles."""

from __future__ import annotations

from ._common import add_parser, declare_outputs, print_json
from .checks import Checker, count, declare_checks, positive, shard


def register(sub) -> None:
    p = add_parser(
        sub,
        "data",
        "build the training set of template/target map pairs (objects, clouds, grasps, maps)",
        "cmt data build --out data --hands shadowhand --profile default\n"
        "  cmt data build --out data --hands shadowhand mano --profile full --shard 3/16   # one of 16 jobs\n"
        "  cmt data merge data                                                          # after all shards\n"
        "  cmt data build --out my_data --meshes my_meshes --hands mano --profile tiny   # my_meshes/<category>/<mesh>",
        description=(
            "Build the training set: generated category instances (or --meshes FOLDER/<category>/<mesh>), "
            "their clouds, task-part-constrained template grasps, ground-truth target grasps (template grasps "
            "carried and refined), the three maps per grasp and one .npz pair per target grasp for `cmt train "
            "--data DIR/pairs`. Resumable: rerun the same command after an interruption. A user mesh may carry "
            "part labels in a sidecar JSON (same stem): {\"part_names\": [...], \"face_labels\": [...]} or "
            "{\"parts\": {\"handle\": [face ids]}}; without labels its grasps are task-free."
        ),
    )
    p.add_argument("action", choices=["build", "merge", "profiles"])
    p.add_argument("dir", nargs="?", help="dataset folder (merge)")
    p.add_argument("--out", help="dataset folder (build)")
    p.add_argument("--hands", nargs="+", help="hands to build for (default: every registered hand)")
    p.add_argument("--profile", default="tiny",
                   help="tiny | default | transfer | full; `cmt data profiles` prints each (default: tiny)")
    p.add_argument("--categories", nargs="+", help="restrict to these categories")
    p.add_argument("--meshes", help="folder of user meshes (<category>/<name>.obj) instead of generated categories")
    p.add_argument("--scale", type=positive, default=1.0, help="scale of the user meshes (0.001 for millimetres)")
    p.add_argument("--shard", type=shard, metavar="K/N", help="process every N-th work item starting at K (0-based)")
    p.add_argument("--limit", type=count(1), help="stop after this many work items that needed work")
    p.add_argument("--seed", type=count(0), default=0)
    p.add_argument("--simulator", help="simulator name (default: the best available), or 'none'")
    p.add_argument("--json", action="store_true", help="print the manifest's counts and yields as JSON")
    p.add_argument("--threads", type=count(1), default=1,
                   help="torch CPU threads (default 1: the batches are small, and on a shared 2-core machine "
                        "2 threads ran a tiny build 6x slower than 1; shard across processes instead)")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=run)
    declare_checks(p, check)
    declare_outputs(p, _outputs)


def check(args) -> None:
    from ..synthesis.errors import DatasetError

    if args.action == "build":
        from ..data.dataset import PROFILES

        if not args.out:
            raise DatasetError("cmt data build: --out DIR is required")
        if args.profile not in PROFILES:
            raise DatasetError(f"unknown --profile {args.profile!r}; profiles: {', '.join(PROFILES)} (`cmt data profiles`)")
        c = Checker(args)
        c.hands(args.hands)
        if args.simulator is not None:
            c.simulator(args.simulator, allow_none=True)
        c.exists(args.meshes, "--meshes", "folder")
    elif args.action == "merge" and not (args.dir or args.out):
        raise DatasetError("cmt data merge: give the dataset folder (cmt data merge DIR)")


def _outputs(args):
    if args.action == "build":
        return [], [args.out]
    if args.action == "merge":
        return [], [args.dir or args.out]
    return [], []


def run(args) -> int:
    from ..data.dataset import PROFILES, DatasetBuilder, merge, parse_shard, summary_lines
    from ..synthesis.errors import DatasetError
    import torch

    torch.set_num_threads(max(1, args.threads))

    if args.action == "profiles":
        rows = {name: prof.describe() for name, prof in PROFILES.items()}
        print_json(rows)
        return 0
    if args.action == "merge":
        folder = args.dir or args.out
        if not folder:
            raise DatasetError("cmt data merge: give the dataset folder (cmt data merge DIR)")
        manifest = merge(folder)
    else:
        if not args.out:
            raise DatasetError("cmt data build: --out DIR is required")
        builder = DatasetBuilder(
            args.out, args.profile, args.hands or (), seed=args.seed, simulator=args.simulator,
            user_meshes=args.meshes, user_scale=args.scale, categories=args.categories, progress=not args.no_progress,
        )
        manifest = builder.build(shard=parse_shard(args.shard), limit=args.limit)
    if args.json:
        print_json({k: manifest[k] for k in ("complete", "missing", "counts", "synthesis_yield")})
    else:
        for line in summary_lines(manifest):
            print(line)
    return 0
