"""The ``cmt`` command line.

Each sub-command lives in its own module exposing ``register(subparsers)``; the module
adds its parser and sets ``func`` (``args -> exit code``). Modules are imported only to
build the parser, so they keep heavy imports inside their handlers.

A command runs in this order: argparse (numbers in range, choices), the probe of its
declared outputs, the command's ``check(args)`` (names of hands and simulators, file
kinds, devices: :mod:`cmt_core.cli.checks`), then the work. Errors end
with one line (``cmt COMMAND: error: ...``), warnings print as ``cmt: warning: ...``.
Ctrl-C ends a command within :data:`INTERRUPT_GRACE_S` seconds even when the work does not
yield to it (a long native call, a busy machine): the files in flight are removed and the
process exits with 130.
"""

from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys
import threading
import time

from ..errors import CmtError
from ._common import check_declared_outputs, warning_format
from .checks import run_checks

#: seconds from Ctrl-C to the exit when the interrupted work is slow to unwind
INTERRUPT_GRACE_S = 1.5
#: commands whose interrupt handling itself writes something (a training checkpoint) get longer
INTERRUPT_GRACE_WRITING_S = {"train": 60.0}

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


class _Interrupt:
    """Ctrl-C for the console command: the main thread gets ``KeyboardInterrupt`` as usual,
    and a watcher thread, woken by the signal itself (``signal.set_wakeup_fd``, so even while
    the main thread sits in a long native call), ends the process if it has not exited within
    the grace time."""

    def __init__(self, command: str):
        self.command = command
        self.grace = INTERRUPT_GRACE_WRITING_S.get(command, INTERRUPT_GRACE_S)
        self.lock = threading.Lock()
        self.reported = False

    def report(self) -> None:
        with self.lock:
            if self.reported:
                return
            self.reported = True
        print(f"cmt {self.command}: interrupted; files are written atomically, nothing is half-written",
              file=sys.stderr, flush=True)

    def install(self) -> None:
        try:
            r, w = os.pipe()
            os.set_blocking(w, False)
            signal.set_wakeup_fd(w, warn_on_full_buffer=False)
        except (ValueError, OSError, AttributeError):  # not the main thread, or no pipes
            return
        threading.Thread(target=self._watch, args=(r,), daemon=True, name="cmt-interrupt").start()

    def _watch(self, fd: int) -> None:
        from ..io import remove_in_flight

        while True:
            try:
                data = os.read(fd, 64)
            except OSError:
                return
            if not data:
                return
            if signal.SIGINT in data:
                break
        time.sleep(self.grace)
        self.report()
        remove_in_flight()
        try:
            sys.stdout.flush()
            sys.stderr.flush()
        finally:
            os._exit(130)


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    interrupt = _Interrupt(args.command)
    if argv is None:
        interrupt.install()
    try:
        with warning_format():
            check_declared_outputs(args)
            run_checks(args)
            return int(args.func(args) or 0)
    except CmtError as exc:
        print(f"cmt {args.command}: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        interrupt.report()
        if argv is None:
            # as the console command: leave without joining worker threads, whose
            # interrupted shutdown would print an "Exception ignored" fragment
            from ..io import remove_in_flight

            remove_in_flight()
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(130)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
