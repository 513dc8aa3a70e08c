"""The plugin registry: one function builds it, nothing is global.

>>> from cmt_core import build_registry
>>> registry = build_registry()
>>> registry.hand_names()            # doctest: +SKIP
['inspire', 'mano', 'shadowhand']
>>> hand = registry.load_hand("shadowhand")   # doctest: +SKIP

Entry points of the group ``cmt`` are loaded unless ``CMT_DISABLE_PLUGIN_AUTOLOAD`` is set
(to anything but ``""``/``0``); the built-in hands and simulators are ordinary entry points
of the ``cmt`` distribution, so with autoload disabled nothing is registered unless
``builtins=True`` is passed (which registers the built-in plugin modules directly).
Set ``CMT_TRACE_PLUGINS=1`` to print each plugin as it loads.

An entry point whose module fails to import (a missing dependency, a half-installed
package) does not stop the others: it is skipped with one warning naming it, its
distribution and the error, listed in :attr:`Registry.broken`, and only asking for a hand
or simulator it may provide fails, with that error. A plugin that imports but registers
badly (duplicate names, misspelt hooks, nothing registered) stays an error.
"""

from __future__ import annotations

import importlib
import os
import sys
import warnings
from dataclasses import dataclass, replace
from importlib import metadata
from typing import Iterable

import pluggy

from . import hookspecs
from .errors import CmtError, PluginError, UnknownHandError, UnknownSimulatorError
from .specs import HandSpec, SimulatorSpec

ENTRY_POINT_GROUP = "cmt"
DISABLE_AUTOLOAD_ENV = "CMT_DISABLE_PLUGIN_AUTOLOAD"
TRACE_ENV = "CMT_TRACE_PLUGINS"

hookimpl = pluggy.HookimplMarker("cmt")

#: the modules behind the built-in entry points (used when autoload is disabled)
BUILTIN_PLUGINS: tuple[str, ...] = (
    "cmt_plugins.hands.shadowhand",
    "cmt_plugins.hands.inspire",
    "cmt_plugins.hands.mano",
    "cmt_plugins.simulators.sapien_sim",
    "cmt_plugins.simulators.geometry",
)


def _env_flag(name: str) -> bool:
    return os.environ.get(name, "").strip().lower() not in ("", "0", "false", "no")


class PluginLoadWarning(UserWarning):
    """An installed cmt plugin failed to import and was skipped."""


@dataclass(frozen=True)
class BrokenPlugin:
    """An entry point of the ``cmt`` group whose module failed to import."""

    name: str  #: the entry point's name
    value: str  #: what it points at (``module`` or ``module:attr``)
    distribution: str  #: "name version" of the installed distribution
    error: str  #: the import error, one line

    def describe(self) -> str:
        return (f"plugin {self.name!r} ({self.value}) of distribution '{self.distribution}' failed to load: "
                f"{self.error}")

    def may_provide(self, name: str) -> bool:
        """Whether a hand or simulator called ``name`` plausibly comes from this plugin (its
        entry point or distribution is named after it)."""
        norm = lambda x: x.lower().replace("-", "_")  # noqa: E731
        return norm(name) in (norm(self.name), norm(self.distribution.split(" ")[0])) or \
            norm(self.distribution.split(" ")[0]).endswith("_" + norm(name))

    def to_dict(self) -> dict:
        return {"name": self.name, "entry_point": self.value, "distribution": self.distribution,
                "broken": True, "error": self.error}


#: broken plugins already warned about in this process (one warning each, however often the
#: registry is built)
_WARNED: set[tuple[str, str]] = set()


class Registry:
    """Hands and simulators registered by plugins, with where each came from."""

    def __init__(self, manager: pluggy.PluginManager, *, broken: Iterable[BrokenPlugin] = (),
                 distributions: dict[int, str] | None = None):
        self.manager = manager
        #: entry points that failed to import (skipped; see the module docstring)
        self.broken: list[BrokenPlugin] = list(broken)
        self._distributions = dict(distributions or {})
        self._hands: dict[str, HandSpec] = {}
        self._simulators: dict[str, SimulatorSpec] = {}
        self._collect()

    # ------------------------------------------------------------------ collection
    def _origin(self, plugin) -> tuple[str, str]:
        name = self.manager.get_name(plugin) or getattr(plugin, "__name__", repr(plugin))
        return name, self._distributions.get(id(plugin), "")

    def _entry_point_plugins(self):
        """(plugin, "distribution version") of every plugin loaded from an entry point."""
        for plugin in self.manager.get_plugins():
            if id(plugin) in self._distributions:
                yield plugin, self._distributions[id(plugin)]

    def _collect(self) -> None:
        registered: dict[int, int] = {}  # id(plugin) -> number of specs it registered
        for impl in self.manager.hook.cmt_register_hands.get_hookimpls():
            name, dist = self._origin(impl.plugin)

            def register(spec, _n=name, _d=dist, _p=impl.plugin):
                registered[id(_p)] = registered.get(id(_p), 0) + 1
                if not isinstance(spec, HandSpec):
                    raise PluginError(f"plugin {_n!r} registered {spec!r}, expected a HandSpec")
                if spec.name in self._hands:
                    other = self._hands[spec.name]
                    raise PluginError(
                        f"hand {spec.name!r} is registered twice: by {other.plugin!r} and by {_n!r}; "
                        "uninstall one of the plugins or rename the hand"
                    )
                self._hands[spec.name] = replace(spec, plugin=_n, distribution=_d)

            impl.function(register=register)
        for impl in self.manager.hook.cmt_register_simulators.get_hookimpls():
            name, dist = self._origin(impl.plugin)

            def register(spec, _n=name, _d=dist, _p=impl.plugin):
                registered[id(_p)] = registered.get(id(_p), 0) + 1
                if not isinstance(spec, SimulatorSpec):
                    raise PluginError(f"plugin {_n!r} registered {spec!r}, expected a SimulatorSpec")
                if spec.name in self._simulators:
                    other = self._simulators[spec.name]
                    raise PluginError(
                        f"simulator {spec.name!r} is registered twice: by {other.plugin!r} and by {_n!r}"
                    )
                self._simulators[spec.name] = replace(spec, plugin=_n, distribution=_d)

            impl.function(register=register)
        self._check_entry_points_registered(registered)

    def _check_entry_points_registered(self, registered: dict[int, int]) -> None:
        """An entry point whose module registers nothing is an error naming where it resolved."""
        for plugin, dist in self._entry_point_plugins():
            if registered.get(id(plugin)):
                continue
            ep = self.manager.get_name(plugin)
            module = getattr(plugin, "__name__", repr(plugin))
            where = getattr(plugin, "__file__", None)
            if where is None:  # a namespace package: a bare folder named like the package
                where = "a folder without __init__.py at " + ", ".join(map(str, getattr(plugin, "__path__", []) or ["?"]))
            raise PluginError(
                f"entry point {ep!r} of distribution '{dist}' loaded module "
                f"{module!r} from {where}, which registers no hands or simulators; if that is not the "
                f"installed package, a folder named {module.split('.')[0]!r} on the path (the current "
                "directory, say) shadows it: run from elsewhere or rename the folder; otherwise call "
                "register(...) in the module's cmt_register_hands hook"
            )

    # ------------------------------------------------------------------ hands
    def hand_names(self) -> list[str]:
        return sorted(self._hands)

    def hand_spec(self, name: str) -> HandSpec:
        try:
            return self._hands[name]
        except KeyError:
            self._raise_if_broken("hand", name)
            raise UnknownHandError(name, list(self._hands), note=self._broken_note()) from None

    def load_hand(self, name: str, device: str = "cpu", **options):
        return self.hand_spec(name).load(device=device, **options)

    # ------------------------------------------------------------------ simulators
    def simulator_names(self) -> list[str]:
        return sorted(self._simulators)

    def simulator_spec(self, name: str) -> SimulatorSpec:
        try:
            return self._simulators[name]
        except KeyError:
            self._raise_if_broken("simulator", name)
            raise UnknownSimulatorError(name, list(self._simulators), note=self._broken_note()) from None

    # ------------------------------------------------------------------ broken plugins
    def _raise_if_broken(self, kind: str, name: str) -> None:
        for b in self.broken:
            if b.may_provide(name):
                raise PluginError(f"{kind} {name!r} is not available: {b.describe()}. Fix or uninstall that plugin")

    def _broken_note(self) -> str:
        if not self.broken:
            return ""
        return "plugins that failed to load (they may provide it): " + "; ".join(
            f"{b.name} ({b.distribution}): {b.error}" for b in self.broken)

    def default_simulator(self) -> SimulatorSpec:
        """The available simulator of highest priority."""
        ranked = sorted(self._simulators.values(), key=lambda s: (-s.priority, s.name))
        for spec in ranked:
            if spec.available()[0]:
                return spec
        raise UnknownSimulatorError("<default>", list(self._simulators))

    def choose_simulator(self, name: str | None = None) -> tuple[SimulatorSpec, str]:
        """The simulator spec to use, and a note (or "") when the default fell back.

        An explicit ``name`` that is unavailable is an error naming why; with no name, the
        available simulator of highest priority, noting any better one that is unavailable.
        """
        if name is not None:
            spec = self.simulator_spec(name)
            ok, why = spec.available()
            if not ok:
                raise CmtError(f"simulator {name!r} is not available: {why}. See `cmt simulators`.")
            return spec, ""
        if not self.simulator_names():
            raise CmtError(
                "no simulator is registered (is CMT_DISABLE_PLUGIN_AUTOLOAD set, or cmt's entry points not installed?)"
            )
        spec = self.default_simulator()
        better = [
            (s, s.available()[1])
            for s in (self.simulator_spec(n) for n in self.simulator_names())
            if s.priority > spec.priority
        ]
        note = ""
        if better:
            skipped = "; ".join(f"{s.name!r} (priority {s.priority}): {why}" for s, why in better)
            note = f"falling back to simulator {spec.name!r} (priority {spec.priority}) because {skipped}"
        return spec, note

    def load_simulator(self, name: str | None = None, **options):
        spec = self.default_simulator() if name is None else self.simulator_spec(name)
        return spec.load(**options)


def _one_line(exc: BaseException) -> str:
    text = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
    return " ".join(text.split())


def _load_entry_points(pm: pluggy.PluginManager) -> tuple[list[BrokenPlugin], dict[int, str]]:
    """Load the ``cmt`` entry points one by one; returns the broken ones and the
    distribution ("name version") of each loaded plugin, by ``id``."""
    broken: list[BrokenPlugin] = []
    dists: dict[int, str] = {}
    for dist in list(metadata.distributions()):
        for ep in dist.entry_points:
            if ep.group != ENTRY_POINT_GROUP or pm.get_plugin(ep.name) or pm.is_blocked(ep.name):
                continue
            where = f"{dist.metadata['name']} {dist.version}"
            if any(b.name == ep.name for b in broken):
                continue  # the same distribution seen twice on the path
            try:
                plugin = ep.load()
            except Exception as exc:  # a missing dependency, a half-installed package, a syntax error
                b = BrokenPlugin(ep.name, ep.value, where, _one_line(exc))
                broken.append(b)
                if (b.name, b.error) not in _WARNED:
                    _WARNED.add((b.name, b.error))
                    warnings.warn(f"skipped {b.describe()}; its hands and simulators are unavailable "
                                  "(`cmt hands` and `cmt simulators` list it)", PluginLoadWarning, stacklevel=3)
                continue
            pm.register(plugin, name=ep.name)
            dists[id(plugin)] = where
    return broken, dists


def build_registry(
    *,
    autoload: bool | None = None,
    builtins: bool | None = None,
    plugins: Iterable[object] = (),
) -> Registry:
    """Build a fresh registry: hook specs, entry points, then ``check_pending``.

    autoload: load the ``cmt`` entry points (default: unless ``CMT_DISABLE_PLUGIN_AUTOLOAD``).
    builtins: register the built-in plugin modules directly (default: only when autoload is
        off; with autoload they arrive through the ``cmt`` distribution's entry points).
    plugins: extra plugin objects or modules to register (tests, embedding applications).
    """
    if autoload is None:
        autoload = not _env_flag(DISABLE_AUTOLOAD_ENV)
    if builtins is None:
        builtins = not autoload
    pm = pluggy.PluginManager("cmt")
    pm.add_hookspecs(hookspecs)
    trace = _env_flag(TRACE_ENV)
    broken: list[BrokenPlugin] = []
    dists: dict[int, str] = {}
    if autoload:
        broken, dists = _load_entry_points(pm)
    if builtins:
        for modname in BUILTIN_PLUGINS:
            if pm.has_plugin(modname):
                continue
            module = importlib.import_module(modname)
            if not pm.is_registered(module):
                pm.register(module, name=modname)
    for p in plugins:
        pm.register(p)
    if trace:
        for name, plugin in pm.list_name_plugin():
            print(f"cmt: plugin {name} from {getattr(plugin, '__file__', plugin)}", file=sys.stderr)
    try:
        pm.check_pending()
    except pluggy.PluginValidationError as exc:
        raise PluginError(f"a cmt plugin implements an unknown hook: {exc}") from exc
    return Registry(pm, broken=broken, distributions=dists)
