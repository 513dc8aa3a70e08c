"""Built-in simulator ``geometry``: force closure with friction cones (no physics engine).

Always available (numpy, scipy, trimesh are core dependencies); the fallback where SAPIEN
is missing. See :mod:`cmt_plugins.simulators.geometry.simulator` for the model and its
constants.
"""

from __future__ import annotations

from cmt_core import SimulatorSpec, hookimpl

PRIORITY = 10  #: below sapien's 100: chosen by default only when SAPIEN is unavailable


def available() -> tuple[bool, str]:
    return True, ""


def load(**options):
    """A :class:`GeometrySimulator`; options override :class:`GeometryConfig` fields."""
    from .simulator import GeometrySimulator

    return GeometrySimulator(**options)


@hookimpl
def cmt_register_simulators(register):
    register(
        SimulatorSpec(
            name="geometry",
            loader=load,
            available=available,
            priority=PRIORITY,
            summary="static force closure: contacts, friction pyramids (mu=0.6, 0.1 kg by default), one LP per gravity direction",
        )
    )
