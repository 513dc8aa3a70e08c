"""``cmt simulators``: list registered simulators, whether each is available, and the default."""

from __future__ import annotations

import sys

from ._common import add_parser, print_json, print_table


def register(sub) -> None:
    p = add_parser(
        sub,
        "simulators",
        "list registered simulators (name, available, why not, priority, plugin)",
        "cmt simulators --json",
        description=(
            "List registered simulators. The default simulator of `cmt evaluate` is the available "
            "one of highest priority (sapien, then the geometry fallback)."
        ),
    )
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(func=run)


def describe(registry) -> list[dict]:
    """One JSON-ready row per registered simulator, highest priority first."""
    try:
        default = registry.default_simulator().name
    except Exception:
        default = None
    rows = []
    for name in registry.simulator_names():
        spec = registry.simulator_spec(name)
        ok, why = spec.available()
        rows.append(
            {
                "name": spec.name,
                "available": bool(ok),
                "why_not": "" if ok else why,
                "priority": spec.priority,
                "default": spec.name == default,
                "plugin": spec.plugin,
                "distribution": spec.distribution,
                "summary": spec.summary,
            }
        )
    rows.sort(key=lambda r: (-r["priority"], r["name"]))
    return rows


def choose_simulator(registry, name: str | None):
    """The simulator spec to use, and a note (or "") when the default fell back.

    An explicit ``name`` that is unavailable is an error naming why; with no name, the
    available simulator of highest priority, noting any better one that is unavailable.
    """
    from ..errors import CmtError

    if name is not None:
        spec = registry.simulator_spec(name)
        ok, why = spec.available()
        if not ok:
            raise CmtError(f"simulator {name!r} is not available: {why}. See `cmt simulators`.")
        return spec, ""
    if not registry.simulator_names():
        raise CmtError(
            "no simulator is registered (is CMT_DISABLE_PLUGIN_AUTOLOAD set, or cmt's entry points not installed?)"
        )
    spec = registry.default_simulator()
    better = [
        (s, s.available()[1])
        for s in (registry.simulator_spec(n) for n in registry.simulator_names())
        if s.priority > spec.priority
    ]
    note = ""
    if better:
        skipped = "; ".join(f"{s.name!r} (priority {s.priority}): {why}" for s, why in better)
        note = f"falling back to simulator {spec.name!r} (priority {spec.priority}) because {skipped}"
    return spec, note


def run(args) -> int:
    from ..plugins import build_registry

    rows = describe(build_registry())
    if args.json:
        print_json(rows)
        return 0
    if not rows:
        print("no simulators registered (is CMT_DISABLE_PLUGIN_AUTOLOAD set, or are the cmt entry points not installed?)")
        return 0
    table = [
        {
            "name": r["name"] + (" *" if r["default"] else ""),
            "available": "yes" if r["available"] else "no",
            "priority": r["priority"],
            "plugin": r["plugin"],
            "why not": r["why_not"],
        }
        for r in rows
    ]
    print_table(table, ["name", "available", "priority", "plugin", "why not"])
    print("* default for `cmt evaluate`", file=sys.stderr)
    return 0
