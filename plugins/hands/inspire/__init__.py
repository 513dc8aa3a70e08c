"""The Inspire RH56 right hand: 6 actuated joints, 6 mimic joints, 16 canonical parts.

Registration is cheap; :func:`_load` parses the URDF (``inspire_right.urdf``, written by
``tools/inspire/build_urdf.py``) and the description (``inspire.toml``) only when the hand is loaded.

Part split. Each of the four fingers has two phalanges: a proximal one and an intermediate
one that is a single rigid piece spanning what a human finger has as middle and distal
phalanges (its joint is driven by the proximal joint through a linkage, a mimic joint
here). So the plugin maps ``<finger>_proximal`` to the canonical proximal part and cuts
the intermediate phalanx across its length, at half its length from its joint, into two
links: ``<finger>_intermediate`` (the real link, proximal half) → canonical *middle* part
and ``<finger>_distal`` (a fixed child link carrying the distal half's primitives) →
canonical *distal* part. Every canonical part of a three-phalanx hand thus has a
counterpart on the Inspire at the place a human part would be, which keeps part maps and
part centres transferable between hands. The thumb has four links: ``thumb_proximal_base``
(the yaw housing at the thumb's root) and ``thumb_proximal`` → thumb proximal,
``thumb_intermediate`` → thumb middle, ``thumb_distal`` → thumb distal. The real hand's
``pinky_*`` links carry the canonical *little* parts. The wrist flange and wrist of the
real palm link sit on an added fixed link, ``wrist_mount``, that collides but carries no
surface points, so the palm part's points and centre stay on the palm.

Frames are the real hand's: root ``base``, in which x points out of the palm, z along the
fingers and y from the little finger to the index finger. Fingertips are the fixed
``<finger>_tip`` links, on the pads. ``tools/inspire/build_urdf.py`` (tables, writes the URDF)
and ``tools/inspire/fit_primitives.py`` (measures the real hand) are maintainer scripts in the
checkout, not installed with the plugin.
"""

from __future__ import annotations

from pathlib import Path

import torch

from cmt_core import HandSpec, hookimpl

#: the plugin's data folder (the URDF and the description file live beside this module)
DATA_DIR = Path(__file__).resolve().parent
DESCRIPTION = DATA_DIR / "inspire.toml"
URDF = DATA_DIR / "inspire_right.urdf"


def _load(device="cpu", surface_points=None, dtype=torch.float32):
    """Build the Inspire :class:`~cmt_core.hands.urdf_hand.URDFHand` (parses the URDF)."""
    from cmt_core.hands.urdf_hand import URDFHand

    return URDFHand(DESCRIPTION, device=device, dtype=dtype, surface_points=surface_points)


@hookimpl
def cmt_register_hands(register):
    register(
        HandSpec(
            name="inspire",
            loader=_load,
            summary="Inspire RH56 (6 actuated, 6 mimic)",
            backend="urdf",
        )
    )
