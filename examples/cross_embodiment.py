"""Cross-embodiment: one ShadowHand template grasp → Inspire and MANO grasps on the same
novel mug, with a comparison table (contact error, penetration, coverage, SR if simulated).

    python examples/cross_embodiment.py --out examples_out/cross --num 8

The contact, part and direction maps are object-centric and name only canonical hand parts,
so the maps sampled from a ShadowHand template drive any hand; each hand's recovery fits its
own kinematics to them (parts a hand lacks are masked). ``--hands shadowhand inspire mano``
adds the same-hand transfer as a baseline; ``--hands gripper3`` a plugin hand.
"""

from __future__ import annotations

import sys

import _common

TEMPLATE_HAND = "shadowhand"


def main(argv: list[str] | None = None) -> int:
    p = _common.parser(__doc__)
    p.add_argument("--hands", nargs="+", default=["inspire", "mano"], help="target hands (default inspire mano)")
    args = p.parse_args(argv)
    template, template_object = _common.template(TEMPLATE_HAND, args)
    target = _common.target(args)
    pipe = _common.pipeline(args)  # one model for every hand
    rows = []
    for hand in args.hands:
        result = pipe.run(
            template, target, _common.task(args), hand=hand, template_object=template_object,
            num=args.num, simulate=args.simulate, simulator=args.simulator,
        )
        _common.save(result, args.out / f"{target.stem}_{hand}.json")
        rows.append(_common.summary_row(result))
    _common.print_table(rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
