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
    _common.transfer_and_report(_common.pipeline(args), args, HAND)
    return 0


if __name__ == "__main__":
    sys.exit(main())
