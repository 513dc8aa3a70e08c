"""Real objects: the shipped mug template transferred onto scanned YCB objects
(../shared/reference/objects/ycb, CC BY 4.0, metres).

    python examples/ycb_transfer.py --out examples_out/ycb --num 8
    python examples/ycb_transfer.py --objects all --hand inspire --no-simulate

The YCB mug is the natural target (same category as the template); the bowl, cups, bottle,
hammer, knife, screwdrivers and power drill are cross-category transfers, each with its
category's task text. Skips with a message (exit 0) when the reference folder is absent;
point ``--reference`` at another copy.
"""

from __future__ import annotations

import sys
from pathlib import Path

import _common

#: YCB object → task text (the category's task in cmt_core.data.tasks)
YCB_TASKS = {
    "025_mug": "hold the mug by its handle",
    "024_bowl": "hold the bowl from the side",
    "065-a_cups": "hold the cup to drink",
    "006_mustard_bottle": "grasp the bottle body to pour",
    "048_hammer": "hold the hammer by the end of the handle to drive a nail",
    "032_knife": "hold the knife by its handle to cut",
    "043_phillips_screwdriver": "hold the screwdriver handle to turn a screw",
    "044_flat_screwdriver": "hold the screwdriver handle to turn a screw",
    "035_power_drill": "hold the drill by its handle with a finger on the trigger",
}
DEFAULT_REFERENCE = Path(__file__).resolve().parents[2] / "shared" / "reference"


def main(argv: list[str] | None = None) -> int:
    p = _common.parser(__doc__, target=False)
    p.add_argument("--reference", type=Path, default=DEFAULT_REFERENCE, metavar="DIR",
                   help="reference data folder holding objects/ycb (default ../shared/reference)")
    p.add_argument("--objects", nargs="+", default=["025_mug"], choices=[*YCB_TASKS, "all"],
                   help="YCB objects (default 025_mug; 'all' for every one listed)")
    p.add_argument("--hand", default="shadowhand", help="target hand (default shadowhand)")
    args = p.parse_args(argv)
    ycb = args.reference / "objects" / "ycb"
    if not ycb.is_dir():
        print(f"skipping: no YCB objects in {ycb} (pass --reference DIR)")
        return 0
    names = list(YCB_TASKS) if "all" in args.objects else args.objects
    template, template_object = _common.template(args.hand, args)
    pipe = _common.pipeline(args)
    rows = []
    for name in names:
        mesh = ycb / name / "nontextured.stl"
        if not mesh.is_file():
            print(f"skipping {name}: {mesh} is missing")
            continue
        result = pipe.run(
            template, mesh, YCB_TASKS[name], hand=args.hand, template_object=template_object,
            num=args.num, simulate=args.simulate, simulator=args.simulator,
        )
        _common.save(result, args.out / f"{name}_{args.hand}.json")
        rows.append(_common.summary_row(result, label=name))
    if rows:
        _common.print_table(rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
