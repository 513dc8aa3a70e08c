"""Argument checks every command runs before it writes a file or loads a model.

Two layers. Numbers are checked by argparse itself (:func:`count`, :func:`positive`,
:func:`non_negative` as ``type=``): a bad one ends with argparse's usage and one error line,
exit 2. Names and files are checked by the command's ``check(args)`` (set with
:func:`declare_checks`), which :func:`cmt_core.cli.main` calls right after parsing and the
probe of the declared outputs: hands
and simulators against the registry (building it imports the plugins, not the hands),
files by content (:mod:`cmt_core.file_kinds`), devices against torch. A failure raises
:class:`~cmt_core.errors.CmtError`: one line, exit 1.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from ..errors import CmtError

#: where the template grasps that ship with cmt live (one per built-in hand, on template_mug.ply)
SHIPPED_TEMPLATES = Path(__file__).resolve().parent.parent / "assets" / "templates"
#: --num above this warns with the expected time
LARGE_NUM = 64
#: rough CPU seconds per grasp of each command (sampling + recovery; simulation adds about as
#: much again), for the expected-time warning of a large --num
SECONDS_PER_GRASP = {"demo": 2.5, "transfer": 2.5, "recover": 1.0, "synthesize": 4.0}
#: fewest object points a transfer samples (``cmt_core.transfer.config.MIN_TARGET_POINTS``;
#: repeated here so that building the parser imports no model code)
MIN_POINTS = 256
#: --num above this is refused: the grasps of one run are optimised in one batch, which
#: holds several MB per grasp (more grasps: several runs with different --seed)
MAX_NUM = 1024
MAX_NUM_WHY = "the grasps of one run are optimised in one batch; for more, run again with another --seed"


class ArgumentCheckError(CmtError):
    """A command-line argument is out of range, names nothing registered, or names a file
    of the wrong kind."""


# ---------------------------------------------------------------------- argparse types
def count(minimum: int = 1, maximum: int | None = None, why: str = ""):
    """``type=`` for an integer option of at least ``minimum`` (and at most ``maximum``,
    ``why`` saying why)."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be at least {minimum}, got {value}")
        if maximum is not None and value > maximum:
            raise argparse.ArgumentTypeError(f"must be at most {maximum}, got {value}" + (f" ({why})" if why else ""))
        return value

    parse.__name__ = "count"  # argparse names the type in its messages
    return parse


def _number(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
    return value


def positive(text: str) -> float:
    """``type=`` for a number above 0 (scales, masses, learning rates)."""
    value = _number(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be above 0, got {text}")
    return value


def non_negative(text: str) -> float:
    """``type=`` for a number of at least 0 (friction)."""
    value = _number(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be at least 0, got {text}")
    return value


def shard(text: str) -> str:
    """``type=`` for ``K/N`` with 0 <= K < N."""
    try:
        k, n = (int(x) for x in text.split("/"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected K/N (e.g. 0/4), got {text!r}") from None
    if n < 1 or not 0 <= k < n:
        raise argparse.ArgumentTypeError(f"K/N needs 0 <= K < N, got {text!r}")
    return text


# ---------------------------------------------------------------------- wiring
def declare_checks(parser: argparse.ArgumentParser, check) -> None:
    """``check(args)`` runs after parsing and the probe of the declared outputs, before the
    command does anything."""
    parser.set_defaults(check=check)


def run_checks(args) -> None:
    check = getattr(args, "check", None)
    if check is not None:
        check(args)


class Checker:
    """The checks of one command's arguments, sharing one registry."""

    def __init__(self, args, command: str | None = None):
        self.args = args
        self.command = command or getattr(args, "command", "cmt")
        self._registry = None

    @property
    def registry(self):
        if self._registry is None:
            from ..plugins import build_registry

            self._registry = build_registry()
        return self._registry

    # ------------------------------------------------------------------ names
    def hand(self, name: str | None, flag: str = "--hand") -> None:
        if name is None:
            return
        self.registry.hand_spec(name)  # UnknownHandError lists the registered ones; a broken plugin says why

    def hands(self, names, flag: str = "--hands") -> None:
        for name in names or ():
            self.hand(name, flag)

    def simulator(self, name: str | None, flag: str = "--simulator", allow_none: bool = False) -> None:
        """A registered, available simulator; with no name, that one exists at all."""
        if allow_none and (name or "").lower() == "none":
            return
        self.registry.choose_simulator(name)

    def device(self, device: str | None) -> None:
        if device is None:
            return
        from ..transfer.model_store import resolve_device

        resolve_device(device)

    # ------------------------------------------------------------------ files
    def exists(self, path, flag: str, what: str = "file") -> Path | None:
        if path is None:
            return None
        p = Path(path)
        if not p.exists():
            raise ArgumentCheckError(f"{flag} {path}: no such {what}")
        return p

    def kind(self, path, flag: str, wanted: str | tuple[str, ...], what: str, hint: str = "") -> str | None:
        """The file kind of ``path``; an error (with ``hint``) when it is missing or none of ``wanted``."""
        if path is None:
            return None
        from ..file_kinds import detect_kind, wrong_kind_message

        wanted = (wanted,) if isinstance(wanted, str) else tuple(wanted)
        kind = detect_kind(path)
        if kind == "missing":
            raise ArgumentCheckError(f"{flag} {path}: no such file" + (f"; {hint}" if hint else ""))
        if kind not in wanted and kind != "unknown":
            raise ArgumentCheckError(f"{flag}: " + wrong_kind_message(path, kind, what))
        return kind

    def grasp_file(self, path, flag: str, hint: str = ""):
        """A readable grasp file (parsed, so a malformed one fails here); returns the GraspSet."""
        if path is None:
            return None
        self.kind(path, flag, "grasp file", "grasp file", hint)
        from ..grasp_file import load_grasp_file

        return load_grasp_file(path)

    def grasps_to_use(self, path, flag: str = "--grasps"):
        """A grasp file whose object mesh is found and whose hand is registered; the GraspSet."""
        gs = self.grasp_file(path, flag)
        gs.require_object_path()
        self.hand(gs.hand)
        return gs

    def object_file(self, path, flag: str = "--object", need_mesh: bool = False, why: str = "") -> str | None:
        kind = self.kind(path, flag, ("mesh", "point cloud", "folder") if need_mesh else ("mesh", "point cloud"),
                         "mesh" if need_mesh else "mesh or point cloud")
        if need_mesh and kind == "point cloud":
            raise ArgumentCheckError(f"{flag} {path} is a point cloud; {why or 'this needs a mesh'}")
        return kind

    def checkpoint(self, path, flag: str = "--checkpoint") -> None:
        if path is None:
            return
        from ..diffusion.checkpoint import resolve_checkpoint

        if Path(path).exists():
            self.kind(path, flag, ("checkpoint", "folder"), "model checkpoint")
        resolve_checkpoint(path)  # CheckpointError says what is missing and how to make one

    # ------------------------------------------------------------------ sizes
    def num(self, num: int | None, command: str | None = None) -> None:
        """Warn, with the expected time, when ``num`` grasps will take long."""
        if num is None or num <= LARGE_NUM:
            return
        per = SECONDS_PER_GRASP.get(command or self.command, 2.0)
        minutes = num * per / 60
        import warnings

        warnings.warn(
            f"--num {num}: expect roughly {minutes:.0f} min on a CPU (about {per:g} s a grasp); progress bars show "
            "on a terminal, Ctrl-C stops without leaving half-written files",
            stacklevel=2,
        )


def template_hint() -> str:
    shipped = sorted(p.name for p in SHIPPED_TEMPLATES.glob("mug_*.json"))
    return (f"the template grasps that ship with cmt are in {SHIPPED_TEMPLATES} ({', '.join(shipped)}), "
            "or make one with `cmt synthesize`")


def fail(message: str) -> None:
    raise ArgumentCheckError(message)


def stderr_note(command: str, message: str) -> None:
    print(f"cmt {command}: {message}", file=sys.stderr)


def add_older_name(p: argparse.ArgumentParser, older: str, flag: str) -> None:
    """``older``, a flag's older name, left out of --help: it sets what ``flag`` (already
    added to ``p``) sets, and prints a one-line note that it is the older name."""
    dest = next(a.dest for a in p._actions if flag in a.option_strings)
    kind = next(a.type for a in p._actions if flag in a.option_strings)

    class OlderName(argparse.Action):
        def __call__(self, parser, namespace, values, option_string=None):
            stderr_note(parser.prog.split()[-1], f"{older} is the older name of {flag}")
            setattr(namespace, self.dest, values)

    p.add_argument(older, type=kind, dest=dest, action=OlderName, default=argparse.SUPPRESS, help=argparse.SUPPRESS)
