"""MANO → MANO: the shipped MANO template on the template mug, transferred
to a novel generated mug (instance 7, unseen in training), simulated, saved.

    python examples/transfer_mano.py --out examples_out/mano --num 8

MANO is a HandModel without URDF: cmt's built-in articulated approximation, or the
official model when ``CMT_MANO_MODEL`` names ``MANO_RIGHT.pkl``.

Without a shipped MANO template, the ShadowHand one drives it (cross-embodiment).
Another category or task: ``--category bowl --task 'hold the bowl from the side'``; your own
object: ``--object my_mug.obj``; no simulation: ``--no-simulate``. Writes
``<out>/<object>_mano.json`` (grasp file, with per-grasp metrics) and ``.maps.npz``.
"""

from __future__ import annotations

import sys

import _common

HAND = "mano"


def main(argv: list[str] | None = None) -> int:
    args = _common.parser(__doc__).parse_args(argv)
    template, template_object = _common.template(HAND, args)
    target = _common.target(args)
    result = _common.pipeline(args).run(
        template, target, _common.task(args), hand=HAND, template_object=template_object,
        num=args.num, simulate=args.simulate, simulator=args.simulator,
    )
    _common.print_table([_common.summary_row(result)])
    _common.save(result, args.out / f"{target.stem}_{HAND}.json")
    return 0


if __name__ == "__main__":
    sys.exit(main())
