"""Built-in simulator ``sapien``: PhysX rigid-body physics through SAPIEN 3 (CPU).

Needs the ``sim`` extra (``pip install 'cmt[sim]'``: sapien, coacd). Registration checks
only that both packages can be found; loading imports them. See
:mod:`cmt_plugins.simulators.sapien_sim.simulator` for the scene, drives and constants.
"""

from __future__ import annotations

import importlib.util

from cmt_core import SimulatorSpec, hookimpl

PRIORITY = 100  #: the preferred simulator whenever it is available


def available() -> tuple[bool, str]:
    missing = [m for m in ("sapien", "coacd") if importlib.util.find_spec(m) is None]
    if missing:
        return False, f"missing package(s) {', '.join(missing)}; install with: pip install 'cmt[sim]'"
    return True, ""


def load(**options):
    """A :class:`SapienSimulator`; options override :class:`SapienConfig` fields."""
    from cmt_core.errors import require

    require("sapien", "sim", "the SAPIEN simulator")
    require("coacd", "sim", "convex decomposition of objects")
    from .simulator import SapienSimulator

    return SapienSimulator(**options)


@hookimpl
def cmt_register_simulators(register):
    register(
        SimulatorSpec(
            name="sapien",
            loader=load,
            available=available,
            priority=PRIORITY,
            summary="PhysX (SAPIEN 3, CPU): PD-driven hand on a virtual 6-DoF arm, coacd object",
        )
    )
