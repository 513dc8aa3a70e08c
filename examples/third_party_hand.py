"""A third-party hand: the example plugin ``gripper3`` (examples/hand_plugin, a three-finger
gripper) driven by the ShadowHand template on the template mug, on a novel mug.

    pip install -e examples/hand_plugin
    python examples/third_party_hand.py --out examples_out/gripper3 --num 8

Nothing in cmt names gripper3: the plugin registers it through the ``cmt`` entry point
(`cmt hands` lists it). Its three two-link fingers carry the canonical index, middle and thumb
parts: map points of the missing middle phalanges go to the nearest phalanx of the same finger,
those of the ring and little fingers are dropped, and recovery fits the rest.
"""

from __future__ import annotations

import sys

import _common

HAND = "gripper3"
TEMPLATE_HAND = "shadowhand"


def main(argv: list[str] | None = None) -> int:
    args = _common.parser(__doc__).parse_args(argv)
    pipe = _common.pipeline(args)
    if HAND not in pipe.registry.hand_names():
        raise SystemExit(f"the {HAND} plugin is not installed: pip install -e examples/hand_plugin")
    _common.transfer_and_report(pipe, args, HAND, TEMPLATE_HAND)
    return 0


if __name__ == "__main__":
    sys.exit(main())
