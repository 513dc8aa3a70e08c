"""Output paths checked before any work: can this file or folder be written?

A command that loads a model, samples and simulates for a minute must not end in a
``PermissionError`` at the last step. :func:`check_outputs` probes each output up front (a
temporary file created and removed in the folder that will receive it) and raises
:class:`~cmt_core.errors.OutputError` naming the path and the reason, in one line.
Nothing is created: a folder that does not exist yet is checked through its nearest
existing parent.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Iterable

from .errors import OutputError

_PROBE_PREFIX = ".cmt-write-check-"


def _nearest_existing(path: Path) -> Path:
    """``path`` or its nearest ancestor that exists (absolute)."""
    p = Path(os.path.abspath(path))
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def _probe_folder(folder: Path, target: Path) -> None:
    """Create and remove a temporary file in the existing folder ``folder``."""
    try:
        fd, name = tempfile.mkstemp(prefix=_PROBE_PREFIX, dir=folder)
    except OSError as exc:
        reason = exc.strerror or type(exc).__name__
        raise OutputError(
            f"cannot write {target}: folder {folder} is not writable ({reason}); choose another output "
            "path or fix the folder's permissions"
        ) from None
    os.close(fd)
    os.unlink(name)


def _check_ancestors(target: Path, folder: Path) -> None:
    """The folder that will hold ``target`` is ``folder`` or can be created below its nearest existing parent."""
    base = _nearest_existing(folder)
    if not base.is_dir():
        raise OutputError(f"cannot write {target}: {base} is a file, not a folder; choose another output path")
    _probe_folder(base, target)


def check_output_file(path: str | os.PathLike) -> Path:
    """Raise :class:`OutputError` unless the file ``path`` can be written (created or replaced)."""
    path = Path(path)
    if str(path) == "":
        raise OutputError("an output file name is empty; give a file path")
    if path.exists():
        if path.is_dir():
            raise OutputError(f"cannot write {path}: it is a folder; give a file name")
        if not os.access(path, os.W_OK):
            raise OutputError(f"cannot write {path}: the file is read-only; choose another output path")
    _check_ancestors(path, path.parent if str(path.parent) else Path("."))
    return path


def check_output_dir(path: str | os.PathLike) -> Path:
    """Raise :class:`OutputError` unless files can be written into the folder ``path`` (which may not exist yet)."""
    path = Path(path)
    if str(path) == "":
        raise OutputError("an output folder name is empty; give a folder path")
    if path.exists() and not path.is_dir():
        raise OutputError(f"cannot write into {path}: it is a file, not a folder; choose another output folder")
    _check_ancestors(path, path)
    return path


def check_outputs(files: Iterable = (), dirs: Iterable = ()) -> None:
    """Check every output file and folder (``None`` entries are skipped); the first failure raises."""
    for check, paths in ((check_output_file, files), (check_output_dir, dirs)):
        for path in paths:
            if path is None:
                continue
            try:
                check(path)
            except OSError as exc:  # e.g. a parent folder that cannot even be looked into
                raise OutputError(
                    f"cannot write {path}: {exc.strerror or type(exc).__name__}; choose another output path"
                ) from None
