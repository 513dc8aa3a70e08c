"""``cmt hands``: list the registered hands, show one (positions, approximated collisions, a
picture), write a plugin package from a URDF (``new``), fit primitives to collision meshes."""

from __future__ import annotations

from contextlib import contextmanager

from ._common import add_parser, print_json, print_table


def register(sub) -> None:
    p = add_parser(
        sub,
        "hands",
        "list registered hands (name, backend, joints, parts, plugin); show one; make a plugin from a URDF",
        "cmt hands --json\n  cmt hands show inspire --picture out/inspire.png\n"
        "  cmt hands new --urdf examples/hand_plugin/cmt_gripper3/gripper3.urdf --name mygripper --out out/cmt-mygripper\n"
        "  cmt hands fit-primitives --urdf plugins/hands/inspire/inspire_right.urdf --out out/inspire_primitives.urdf",
    )
    p.add_argument("action", nargs="?", choices=["list", "show", "new", "fit-primitives"], default="list")
    p.add_argument("name", nargs="?", help="hand to show (with 'show')")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.add_argument("--picture", metavar="FILE.png", help="show: draw the open pose, parts coloured, into FILE.png")
    p.add_argument("--urdf", metavar="FILE", help="new, fit-primitives: the hand's URDF")
    p.add_argument("--name", dest="hand_name", metavar="NAME", help="new: the new hand's registry name")
    p.add_argument("--out", metavar="PATH", help="new: the package folder to write; fit-primitives: a URDF to write")
    p.add_argument("--left", action="store_true", help="new: the URDF is a left hand")
    p.add_argument("--convex", action="store_true",
                   help="fit-primitives: keep a link's convex mesh pieces where primitives deviate more than the "
                        "tolerance (as `cmt hands new` does); written as OBJ files beside --out")
    p.set_defaults(func=run)


def describe(registry, name: str, hand=None) -> dict:
    spec = registry.hand_spec(name)
    hand = hand or spec.load()
    info = hand.describe()
    info.update(summary=spec.summary, plugin=spec.plugin, distribution=spec.distribution, urdf=hand.urdf_path())
    return info


def _approximated_lines(info: dict) -> list[str]:
    """One line per link whose collision cmt's model approximates or lacks."""
    from ..hands.fit import FIT_TOLERANCE

    lines = []
    for link, rec in info["approximated"].items():
        kinds = str(rec.get("kind", "primitive")).split("+")
        same = "convex pieces" if set(kinds) == {"convex piece"} else "primitives"
        where = (f"written into the URDF: simulators collide with the same {same}" if rec.get("where") == "urdf"
                 else "fitted as the hand loads: simulators still collide with the URDF's mesh")
        if len(kinds) > 1:
            counts = {k: kinds.count(k) for k in dict.fromkeys(kinds)}
            if set(counts) == {"convex piece"}:
                shape = f"{len(kinds)} convex pieces"
            else:
                shape = f"{len(kinds)} primitives (" + ", ".join(
                    f"{n} {k}{'es' if n > 1 and k == 'box' else 's' if n > 1 else ''}" for k, n in counts.items()) + ")"
        else:
            shape = kinds[0]
        worst = float(rec["worst_mm"])
        over = f", more than the {FIT_TOLERANCE * 1000:.0f} mm aimed for" if round(worst, 1) > FIT_TOLERANCE * 1000 else ""
        how = "kept from" if same == "convex pieces" else "fitted to"
        lines.append(f"{link}: {shape} {how} its collision mesh, worst deviation {worst:.1f} mm{over} ({where})")
    for link in info["unmodelled_meshes"]:
        lines.append(f"{link}: collides by mesh in the URDF (simulators), absent from cmt's model (it carries no part)")
    return lines


def show(registry, args) -> int:
    from ..viz.hand_picture import position_rows, save_hand_picture

    hand = registry.load_hand(args.name)
    info = describe(registry, args.name, hand)
    info["palm"] = {"centre": list(hand.palm.centre), "normal": list(hand.palm.normal), "finger": list(hand.palm.finger)}
    info["open_pose_positions"] = position_rows(hand)
    if args.picture:
        info["picture"] = str(save_hand_picture(hand, args.picture))
    if args.json:
        print_json(info)
        return 0
    for key, value in info.items():
        if key in ("open_pose_positions", "approximated", "unmodelled_meshes"):
            continue
        if key == "joint_limits":
            value = ", ".join(f"{n}[{a:.3f},{b:.3f}]" for n, a, b in zip(info["joint_names"], *value))
        elif isinstance(value, list):
            value = ", ".join(map(str, value))
        print(f"{key:>20}: {value}")
    lines = _approximated_lines(info)
    alike = "none (cmt's model and the URDF collide alike)" if info["urdf"] else "none"
    print(f"{'approximated':>20}: " + (lines[0] if lines else alike))
    for line in lines[1:]:
        print(" " * 22 + line)
    print("open pose, root frame (m):")
    for row in info["open_pose_positions"]:
        x, y, z = row["xyz"]
        part = f"  [{row['part']}]" if row.get("part") else ""
        print(f"  {row['kind']:<8} {row['name']:<28} {x:+.4f} {y:+.4f} {z:+.4f}{part}")
    return 0


def new(args) -> int:
    from ..errors import CmtError
    from ..hands.new_package import write_plugin_package
    from ..hands.urdf_hand import URDFHand
    from ..viz.hand_picture import save_hand_picture

    missing = [f for f, v in (("--urdf", args.urdf), ("--name", args.hand_name), ("--out", args.out)) if not v]
    if missing:
        raise CmtError(f"cmt hands new needs {', '.join(missing)}: cmt hands new --urdf FILE --name NAME --out DIR")
    pkg = write_plugin_package(args.urdf, args.hand_name, args.out, left=args.left)
    picture = save_hand_picture(URDFHand(pkg.description), pkg.root / f"{args.hand_name}.png")
    if args.json:
        print_json({"package": str(pkg.root), "module": pkg.module, "description": str(pkg.description),
                    "urdf": str(pkg.urdf), "picture": str(picture), "link_parts": pkg.guess.link_parts,
                    "fitted": pkg.fitted, "reasons": pkg.guess.reasons})
        return 0
    print(f"wrote the plugin package {pkg.root} (module {pkg.module}); what was guessed, and why:")
    for reason in pkg.guess.reasons:
        print(f"  - {reason}")
    print(f"picture of the open hand, coloured by part: {picture}")
    print(f"next: check {pkg.description}, then `pip install -e {pkg.root}` and `pytest {pkg.root / 'tests'}`")
    return 0


def fit_primitives(args) -> int:
    from ..errors import CmtError
    from ..hands.description import parse_urdf
    from ..hands.fit import fit_link_meshes, write_fitted_urdf

    if not args.urdf:
        raise CmtError("cmt hands fit-primitives needs --urdf FILE (and --out FILE.urdf to write the result)")
    fits = fit_link_meshes(parse_urdf(args.urdf), convex=args.convex)
    if args.out:
        write_fitted_urdf(args.urdf, fits, args.out)
    if args.json:
        print_json({"urdf": args.urdf, "out": args.out, "fits": {
            l: {"kind": f.kind, "primitives": [{"kind": p.kind, "dims": list(p.dims), "origin": [list(r) for r in p.origin]}
                                                for p in f.primitives],
                "meshes": list(f.meshes), "worst_mm": f.worst_mm, "mean_mm": f.mean_mm} for l, f in fits.items()}})
        return 0
    if not fits:
        print("no link has mesh collision: nothing to fit")
    for f in fits.values():
        print(f.summary())
    if args.out:
        kept = " and convex pieces" if any(p.kind == "convex" for f in fits.values() for p in f.primitives) else ""
        print(f"wrote {args.out}: mesh collisions of those links replaced by the primitives{kept}")
    return 0


def run(args) -> int:
    from ..plugins import build_registry

    if args.action == "new":
        return new(args)
    if args.action == "fit-primitives":
        return fit_primitives(args)
    registry = build_registry()
    if args.action == "show":
        if not args.name:
            raise SystemExit("cmt hands show: give a hand name (see `cmt hands`)")
        return show(registry, args)
    with quiet_backend_notices():  # the backend column says which backend each hand uses
        infos = [describe(registry, n) for n in registry.hand_names()]
    broken = registry.broken
    if args.json:
        print_json(infos + [b.to_dict() for b in broken])
        return 0
    if not infos and not broken:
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
    rows += [{"name": f"{b.name} (broken)", "backend": "-", "D": "-", "P": "-", "K": "-", "parts": "-",
              "plugin": b.name, "distribution": b.distribution} for b in broken]
    print_table(rows, ["name", "backend", "D", "P", "K", "parts", "plugin", "distribution"])
    for b in broken:
        print(f"broken: {b.describe()}")
    return 0


@contextmanager
def quiet_backend_notices():
    """Silence the hands' load-time notices (which backend a hand runs on) while listing."""
    import logging

    logger = logging.getLogger("cmt.hands")
    level = logger.level
    logger.setLevel(logging.ERROR)
    try:
        yield
    finally:
        logger.setLevel(level)
