"""Hook specifications of cmt (specifications only; see :mod:`cmt_core.plugins`).

A plugin is a module (or object) with functions marked ``@cmt_core.hookimpl``, exposed
through the ``cmt`` entry-point group::

    [project.entry-points.cmt]
    myhand = "my_package.cmt_plugin"

Hooks grow by adding keyword arguments only, so older plugins keep working.
"""

from __future__ import annotations

import pluggy

hookspec = pluggy.HookspecMarker("cmt")


@hookspec
def cmt_register_hands(register):
    """Register hands: call ``register(HandSpec(...))`` once per hand.

    Registration must be cheap: no URDF parsing and no heavy import; the spec's ``loader``
    builds the :class:`~cmt_core.hands.model.HandModel` when asked.
    """


@hookspec
def cmt_register_simulators(register):
    """Register simulators: call ``register(SimulatorSpec(...))`` once per simulator."""
