"""Small helpers shared by the sub-commands."""

from __future__ import annotations

import argparse
import json
import sys


def add_parser(sub, name: str, help: str, example: str, description: str | None = None) -> argparse.ArgumentParser:
    """A sub-command parser whose ``--help`` ends with a worked example."""
    return sub.add_parser(
        name,
        help=help,
        description=description or help,
        epilog=f"example:\n  {example}",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )


def declare_outputs(parser: argparse.ArgumentParser, outputs) -> None:
    """Name what a command writes: ``outputs(args) -> (files, dirs)``, lists of paths (``None``
    skipped). :func:`check_declared_outputs` probes them before the command does any work."""
    parser.set_defaults(outputs=outputs)


def check_declared_outputs(args) -> None:
    """Raise :class:`~cmt_core.errors.OutputError` when a declared output cannot be written."""
    from ..output_paths import check_outputs

    outputs = getattr(args, "outputs", None)
    if outputs is None:
        return
    files, dirs = outputs(args)
    check_outputs(files, dirs)


def print_json(obj) -> None:
    json.dump(obj, sys.stdout, indent=2, sort_keys=False)
    sys.stdout.write("\n")


def print_table(rows: list[dict], columns: list[str]) -> None:
    """Plain fixed-width table on stdout."""
    widths = {c: max(len(c), *(len(str(r.get(c, ""))) for r in rows)) if rows else len(c) for c in columns}
    print("  ".join(c.ljust(widths[c]) for c in columns))
    print("  ".join("-" * widths[c] for c in columns))
    for r in rows:
        print("  ".join(str(r.get(c, "")).ljust(widths[c]) for c in columns))
