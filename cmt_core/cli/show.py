"""``cmt show``: pictures (PNG + an offline HTML viewer) of a grasp file or maps files."""

from __future__ import annotations

from ._common import add_parser, declare_outputs, print_json
from .checks import count, declare_checks, positive

SUFFIXES = {".json": "grasp file", ".npz": "maps file"}

#: the example of --help (tests run it as written, from the repository root)
EXAMPLE = (
    "cmt show cmt_core/assets/templates/mug_hold_handle_shadowhand.json --grasps 1 --out out/pictures\n"
    "  cmt show out/mug_maps.npz out/mug_inspire.maps.npz --out out/pictures   # template → target maps"
)


def register(sub) -> None:
    p = add_parser(
        sub,
        "show",
        "draw a grasp file (the hand on its object) or maps files (contact, part, direction)",
        EXAMPLE,
        description=(
            "Write pictures of FILE into --out and print their paths. A grasp file (.json, "
            "docs/grasp_file.md) gives one PNG per grasp (front, side and top views; hand points coloured "
            "by canonical part, the object by the grasp's contact map). A maps file (.npz, from "
            "`cmt maps` or a predictor) gives one PNG per map row (contact, part, direction); it "
            "needs its 'points' or --object. Two maps files give the side-by-side transfer figure "
            "(FILE the template, FILE2 the target). Each run also writes one self-contained HTML "
            "viewer (drag to rotate, wheel to zoom; no network) unless --no-html."
        ),
    )
    p.add_argument("file", metavar="FILE", help="grasp file (.json) or maps file (.npz)")
    p.add_argument("file2", metavar="FILE2", nargs="?", help="second maps file (.npz): draw FILE → FILE2 side by side")
    p.add_argument("--out", metavar="DIR", default="pictures", help="output folder (default: ./pictures)")
    p.add_argument("--grasps", type=count(1), default=None, metavar="K",
                   help="grasps (or map rows) to draw, from the first (default 4; 1 for two maps files)")
    p.add_argument("--no-html", action="store_true", help="PNGs only, no HTML viewer")
    p.add_argument("--object", action="append", metavar="MESH",
                   help="object mesh or point cloud: where maps without 'points' lie (give it twice for "
                        "FILE and FILE2), or a replacement for a grasp file's mesh")
    p.add_argument("--scale", type=positive, default=1.0, help="scale applied to --object for maps (0.001 for millimetres)")
    p.add_argument("--json", action="store_true", help="print the written paths as a JSON list")
    p.set_defaults(func=run)
    declare_checks(p, check)
    declare_outputs(p, lambda a: ([], [a.out]))


def check(args) -> None:
    from pathlib import Path

    from ..errors import CmtError

    files = [args.file] + ([args.file2] if args.file2 else [])
    for f in files:
        _kind(Path(f))
    if len(args.object or ()) > len(files):
        raise CmtError(f"--object given {len(args.object)} times for {len(files)} file(s)")
    for o in args.object or ():
        if not Path(o).exists():
            raise CmtError(f"--object {o}: no such file")


def _kind(path) -> str:
    """'grasp file' or 'maps file', told by content; an error naming what else ``path`` is."""
    from ..errors import CmtError
    from ..file_kinds import WHERE, detect_kind

    kind = detect_kind(path)
    if kind == "missing":
        raise CmtError(f"{path} does not exist")
    if kind in ("grasp file", "maps file"):
        return kind
    if kind == "unknown" and path.is_file() and path.suffix.lower() in SUFFIXES:
        return SUFFIXES[path.suffix.lower()]  # its reader says what is wrong with it
    what = {"unknown": "not a file cmt reads", "folder": "a folder"}.get(kind, f"a {kind}")
    where = f" ({WHERE[kind]})" if kind in WHERE else ""
    raise CmtError(f"{path} is {what}{where}; cmt show draws grasp files (.json) and maps files (.npz)")


def run(args) -> int:
    from pathlib import Path

    from ..viz import PictureError, render_grasp_file, render_maps_file, render_transfer_files

    if args.grasps is not None and args.grasps < 1:
        raise PictureError(f"--grasps must be at least 1, got {args.grasps}")
    files = [Path(args.file)] + ([Path(args.file2)] if args.file2 else [])
    kinds = [_kind(f) for f in files]
    objects = list(args.object or [])
    if len(objects) > len(files):
        raise PictureError(f"--object given {len(objects)} times for {len(files)} file(s)")
    objects += [None] * (len(files) - len(objects))
    html = not args.no_html
    if len(files) == 2:
        if kinds != ["maps file", "maps file"]:
            raise PictureError("two files are drawn side by side only when both are maps files (.npz)")
        written = render_transfer_files(files[0], files[1], args.out, html, template_object=objects[0],
                                        target_object=objects[1], scale=args.scale, max_maps=args.grasps or 1)
    elif kinds[0] == "grasp file":
        written = render_grasp_file(files[0], args.out, args.grasps or 4, html, object=objects[0])
    else:
        written = render_maps_file(files[0], args.out, objects[0], html, scale=args.scale,
                                   max_maps=args.grasps or 4)
    if args.json:
        print_json([str(p) for p in written])
        return 0
    for path in written:
        print(path)
    return 0

