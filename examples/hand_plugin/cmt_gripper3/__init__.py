"""A third-party cmt hand plugin: a three-finger gripper.

Installing this package (``pip install -e examples/hand_plugin``) adds the hand
``gripper3`` to ``cmt hands``; cmt finds it through the ``cmt`` entry point declared in
this package's pyproject.toml. Nothing in cmt itself names it.
"""

from __future__ import annotations

from pathlib import Path

from cmt_core import HandSpec, hookimpl

DESCRIPTION = Path(__file__).with_name("gripper3.toml")


def load(device: str = "cpu", surface_points: int | None = None, **_ignored):
    """Build the gripper's HandModel (parses the URDF; called lazily by cmt)."""
    from cmt_core.hands.urdf_hand import URDFHand

    return URDFHand(DESCRIPTION, device=device, surface_points=surface_points)


@hookimpl
def cmt_register_hands(register):
    register(HandSpec(name="gripper3", loader=load, summary="example three-finger gripper (3 actuated, 3 mimic)", backend="urdf"))
