"""``cmt import``: grasps published by DexGraspNet or DexGraspBench → cmt grasp files."""

from __future__ import annotations

import sys

from ._common import add_parser, print_json

DGN_EXAMPLE = ("cmt import dexgraspnet DexGraspNet/data/dataset/sem-Bottle-437678d4bc6be981c8724d5673a063a6.npy "
               "--out imported/dexgraspnet")
DGB_EXAMPLE = ("cmt import dexgraspbench DexGraspBench/output/example_shadow/graspdata --root DexGraspBench "
               "--out imported/dexgraspbench")


def register(sub) -> None:
    p = add_parser(
        sub, "import", "read DexGraspNet or DexGraspBench grasps into cmt grasp files",
        f"{DGN_EXAMPLE}\n  {DGB_EXAMPLE}",
        description=(
            "Convert published ShadowHand grasps into cmt grasp files (one per object and scale), naming the "
            "object's own convex pieces at that scale. Their joints and root frame are mapped onto cmt's "
            "ShadowHand by tables derived from their hand models by forward kinematics (docs/importing.md). "
            "Their pickled .npy files are read without running code: a file whose pickle names anything but "
            "numpy arrays is refused."
        ),
    )
    which = p.add_subparsers(dest="dataset", metavar="DATASET", required=True)
    a = add_parser(which, "dexgraspnet", "DexGraspNet: one <object code>.npy (a list of grasps) per object", DGN_EXAMPLE)
    a.add_argument("file", metavar="FILE.npy", help="a DexGraspNet dataset file, data/dataset/<object code>.npy")
    a.add_argument("--meshdata", metavar="DIR", help="folder holding <object code>/coacd/decomposed.obj (default: ../meshdata beside the file's folder)")
    a.add_argument("--out", required=True, metavar="DIR", help="folder for the grasp files")
    a.add_argument("--json", action="store_true", help="print what was written as JSON")
    a.set_defaults(func=run_dexgraspnet)
    b = add_parser(which, "dexgraspbench", "DexGraspBench: one .npy per grasp, a file or a folder of them", DGB_EXAMPLE)
    b.add_argument("path", metavar="PATH", help="a DexGraspBench grasp .npy, or a folder searched recursively for them")
    b.add_argument("--root", required=True, metavar="DIR", help="the folder their obj_path is relative to (their repository root)")
    b.add_argument("--out", required=True, metavar="DIR", help="folder for the grasp files")
    b.add_argument("--json", action="store_true", help="print what was written as JSON")
    b.set_defaults(func=run_dexgraspbench)
    for q in (a, b):
        q.set_defaults(outputs=lambda args: ([], [args.out]))


def _report(args, report, dataset: str) -> int:
    if args.json:
        print_json({"dataset": dataset, **report.summary()})
        return 0
    print(f"cmt import {dataset}: {report.grasps} grasps into {len(report.files)} files in {args.out}")
    for f in report.files:
        print(f"  {f}")
    if report.clamped_grasps:
        print(f"  {report.clamped_grasps} grasps had joints outside cmt's limits, clamped (at most {report.worst_clamp:.3f} rad; "
              "each grasp's source.clamped_rad says which)")
    for line in report.skipped[:10]:
        print(f"  skipped: {line}", file=sys.stderr)
    if len(report.skipped) > 10:
        print(f"  ... and {len(report.skipped) - 10} more skipped (see --json)", file=sys.stderr)
    return 0


def run_dexgraspnet(args) -> int:
    from ..importers import import_dexgraspnet

    return _report(args, import_dexgraspnet(args.file, args.out, meshdata=args.meshdata), "dexgraspnet")


def run_dexgraspbench(args) -> int:
    from ..importers import import_dexgraspbench

    return _report(args, import_dexgraspbench(args.path, args.root, args.out), "dexgraspbench")
