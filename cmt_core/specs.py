"""What plugins register: cheap descriptions that load the real thing lazily."""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Any, Callable

_NAME = re.compile(r"^[a-z][a-z0-9_\-]*$")


def _check_name(kind: str, name: str) -> None:
    if not isinstance(name, str) or not _NAME.match(name):
        raise ValueError(
            f"{kind} name {name!r} is invalid: use lower-case letters, digits, '_' or '-', starting with a letter"
        )


@dataclass(frozen=True)
class HandSpec:
    """A registered hand.

    ``loader(device=..., **options)`` returns a :class:`~cmt_core.hands.model.HandModel`.
    ``plugin`` and ``distribution`` are filled in by the registry.
    """

    name: str
    loader: Callable[..., Any]
    summary: str = ""
    backend: str = "urdf"
    plugin: str = ""
    distribution: str = ""

    def __post_init__(self):
        _check_name("hand", self.name)
        if not callable(self.loader):
            raise TypeError(f"HandSpec {self.name!r}: loader must be callable")

    def load(self, device: str = "cpu", **options):
        """Build the hand model (parses URDFs, samples surfaces: not cheap)."""
        hand = self.loader(device=device, **options)
        if getattr(hand, "name", None) is None:
            raise TypeError(f"hand plugin {self.plugin or self.name!r} returned an object without a name")
        return hand


@dataclass(frozen=True)
class SimulatorSpec:
    """A registered simulator.

    ``loader(**options)`` returns a simulator object; ``available()`` returns
    ``(True, "")`` or ``(False, why)`` without importing heavy packages when possible.
    ``priority``: higher is preferred as the default simulator.
    """

    name: str
    loader: Callable[..., Any]
    available: Callable[[], tuple[bool, str]] = field(default=lambda: (True, ""))
    priority: int = 0
    summary: str = ""
    plugin: str = ""
    distribution: str = ""

    def __post_init__(self):
        _check_name("simulator", self.name)
        if not callable(self.loader):
            raise TypeError(f"SimulatorSpec {self.name!r}: loader must be callable")

    def load(self, **options):
        ok, why = self.available()
        if not ok:
            raise RuntimeError(f"simulator {self.name!r} is not available: {why}")
        return self.loader(**options)
