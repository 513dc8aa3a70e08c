"""ShadowHand → ShadowHand: the shipped ShadowHand template on the template mug, transferred
to a novel generated mug (instance 7, unseen in training), simulated, saved.

    python examples/transfer_shadowhand.py --out examples_out/shadowhand --num 8

Another category or task: ``--category bowl --task 'hold the bowl from the side'``; your own
object: ``--object my_mug.obj``; no simulation: ``--no-simulate``. Writes
``<out>/<object>_shadowhand.json`` (grasp file, with per-grasp metrics) and ``.maps.npz``.
"""

from __future__ import annotations

import sys

import _common

HAND = "shadowhand"


def main(argv: list[str] | None = None) -> int:
    args = _common.parser(__doc__).parse_args(argv)
    _common.transfer_and_report(_common.pipeline(args), args, HAND)
    return 0


if __name__ == "__main__":
    sys.exit(main())
