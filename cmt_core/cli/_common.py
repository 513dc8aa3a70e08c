"""Small helpers shared by the sub-commands."""

from __future__ import annotations

import argparse
import json
import logging
import sys
from contextlib import contextmanager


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


#: third-party loggers whose warnings are about their own internals (mesh repair notes,
#: unread URDF elements) rather than anything a cmt user can act on: only errors pass
QUIET_LOGGERS = ("trimesh", "yourdfpy", "pytorch_kinematics")
#: third-party warnings (message patterns) that say nothing a cmt user can act on: SAPIEN's
#: missing system Vulkan (cmt's physics scenes have no render system)
QUIET_WARNINGS = (r".*Failed to find system libvulkan.*",)


class _WarningFormat:
    """Every warning of a command as one line, ``cmt: warning: ...``, each text once."""

    def __init__(self, stream=None):
        self.stream = stream
        self.seen: set[str] = set()

    def show(self, message, category, filename, lineno, file=None, line=None) -> None:
        text = " ".join(str(message).split())
        if text in self.seen:
            return
        self.seen.add(text)
        print(f"cmt: warning: {text}", file=self.stream or sys.stderr, flush=True)


class _LogHandler(logging.Handler):
    """Log records as ``cmt: warning: ...`` on the stderr of the moment (tests swap it)."""

    def emit(self, record) -> None:
        text = " ".join(record.getMessage().split())
        print(f"cmt: {record.levelname.lower()}: {text}", file=sys.stderr, flush=True)


@contextmanager
def warning_format():
    """While a command runs: Python warnings and log records (WARNING and above) go to
    stderr as ``cmt: warning: ...`` lines, without source lines, each distinct text once;
    the loggers of :data:`QUIET_LOGGERS` only report errors. Restored afterwards."""
    import warnings

    fmt = _WarningFormat()
    handler = _LogHandler(logging.WARNING)
    root = logging.getLogger()
    quiet = {name: logging.getLogger(name).level for name in QUIET_LOGGERS}
    with warnings.catch_warnings():
        warnings.simplefilter("default")
        for pattern in QUIET_WARNINGS:
            warnings.filterwarnings("ignore", message=pattern)
        warnings.showwarning = fmt.show
        root.addHandler(handler)
        for name in quiet:
            logging.getLogger(name).setLevel(logging.ERROR)
        try:
            yield
        finally:
            root.removeHandler(handler)
            for name, level in quiet.items():
                logging.getLogger(name).setLevel(level)
