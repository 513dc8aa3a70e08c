"""The ``cmt`` command line (DESIGN.md §9).

Each sub-command lives in its own module exposing ``register(subparsers)``; the module
adds its parser and sets ``func`` (``args -> exit code``). Modules are imported only to
build the parser, so they keep heavy imports inside their handlers.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from ..errors import CmtError
from ._common import check_declared_outputs, warning_format

#: sub-commands, in the order ``cmt --help`` lists them (module: the name, '-' as '_')
COMMAND_MODULES: tuple[str, ...] = (
    "hands",
    "simulators",
    "demo",
    "synthesize",
    "maps",
    "recover",
    "transfer",
    "evaluate",
    "show",
    "import",
    "data",
    "train",
    "eval-model",
    "bench",
)
#: sub-commands whose module has another name (``import`` is a Python keyword)
MODULE_NAMES: dict[str, str] = {"import": "import_grasps"}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="cmt",
        description="Contact map transfer for dexterous grasping, for any registered hand.",
        epilog="Run 'cmt COMMAND --help' for a command's options and an example.",
    )
    parser.add_argument("--version", action="version", version=_version())
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        module_name = f"{__name__}.{MODULE_NAMES.get(name, name.replace('-', '_'))}"
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:
            if exc.name == module_name:
                continue  # command not part of this build
            raise
        module.register(sub)
    return parser


def _version() -> str:
    from .. import __version__

    return f"cmt {__version__}"


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        with warning_format():
            check_declared_outputs(args)
            return int(args.func(args) or 0)
    except CmtError as exc:
        print(f"cmt {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"cmt {args.command}: interrupted; files are written atomically, nothing is half-written", file=sys.stderr)
        if argv is None:
            # as the console command: leave without joining worker threads, whose
            # interrupted shutdown would print an "Exception ignored" fragment
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(130)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
