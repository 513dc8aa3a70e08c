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
    for b in registry.broken:
        rows.append({"name": b.name, "available": False, "why_not": f"plugin failed to load: {b.error}",
                     "priority": None, "default": False, "plugin": b.name, "distribution": b.distribution,
                     "summary": "", "broken": True})
    return rows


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
            "name": r["name"] + (" *" if r["default"] else "") + (" (broken)" if r.get("broken") else ""),
            "available": "yes" if r["available"] else "no",
            "priority": "-" if r["priority"] is None else r["priority"],
            "plugin": r["plugin"],
            "why not": r["why_not"],
        }
        for r in rows
    ]
    print_table(table, ["name", "available", "priority", "plugin", "why not"])
    print("* default for `cmt evaluate`", file=sys.stderr)
    return 0
