"""Inspire → Inspire: the shipped Inspire template on the template mug, transferred
to a novel generated mug (instance 7, unseen in training), simulated, saved.

    python examples/transfer_inspire.py --out examples_out/inspire --num 8

The Inspire hand has 6 actuated joints and two-phalanx fingers; its plugin labels each
link's points with canonical parts, so the same maps drive it as drive a five-finger hand.

Without a shipped Inspire template, the ShadowHand one drives it (cross-embodiment).
Another category or task: ``--category bowl --task 'hold the bowl from the side'``; your own
object: ``--object my_mug.obj``; no simulation: ``--no-simulate``. Writes
``<out>/<object>_inspire.json`` (grasp file, with per-grasp metrics) and ``.maps.npz``.
"""

from __future__ import annotations

import sys

import _common

HAND = "inspire"


def main(argv: list[str] | None = None) -> int:
    args = _common.parser(__doc__).parse_args(argv)
    _common.transfer_and_report(_common.pipeline(args), args, HAND)
    return 0


if __name__ == "__main__":
    sys.exit(main())
