"""``cmt hands``: list the registered hands, or show one."""

from __future__ import annotations

from ._common import add_parser, print_json, print_table


def register(sub) -> None:
    p = add_parser(
        sub,
        "hands",
        "list registered hands (name, backend, joints, parts, plugin)",
        "cmt hands --json\n  cmt hands show inspire",
    )
    p.add_argument("action", nargs="?", choices=["list", "show"], default="list")
    p.add_argument("name", nargs="?", help="hand to show (with 'show')")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(func=run)


def describe(registry, name: str) -> dict:
    spec = registry.hand_spec(name)
    hand = spec.load()
    info = hand.describe()
    info.update(summary=spec.summary, plugin=spec.plugin, distribution=spec.distribution, urdf=hand.urdf_path())
    return info


def run(args) -> int:
    from ..plugins import build_registry

    registry = build_registry()
    if args.action == "show":
        if not args.name:
            raise SystemExit("cmt hands show: give a hand name (see `cmt hands`)")
        info = describe(registry, args.name)
        if args.json:
            print_json(info)
        else:
            for key, value in info.items():
                if key == "joint_limits":
                    value = ", ".join(f"{n}[{a:.3f},{b:.3f}]" for n, a, b in zip(info["joint_names"], *value))
                elif isinstance(value, list):
                    value = ", ".join(map(str, value))
                print(f"{key:>20}: {value}")
        return 0
    infos = [describe(registry, n) for n in registry.hand_names()]
    if args.json:
        print_json(infos)
        return 0
    if not infos:
        print("no hands registered (is CMT_DISABLE_PLUGIN_AUTOLOAD set?)")
        return 0
    rows = [
        {
            "name": i["name"],
            "backend": i["backend"],
            "D": i["num_joints"],
            "P": i["num_surface_points"],
            "K": i["num_keypoints"],
            "parts": len(i["parts_present"]),
            "plugin": i["plugin"],
            "distribution": i["distribution"],
        }
        for i in infos
    ]
    print_table(rows, ["name", "backend", "D", "P", "K", "parts", "plugin", "distribution"])
    return 0
