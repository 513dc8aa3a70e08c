"""File helpers shared by every writer in cmt: atomic files and folders, shards, stable seeds.

A file is written **atomically**: into a temporary file in the same folder (``.<name>.*.tmp``,
so no ``*.npz``/``*.json`` glob ever sees it), given the permission bits a plain ``open``
would give, then moved over the target with :func:`os.replace`. A reader sees the old file
or the new one, never half of one; a failed write leaves the old file and no temporary.

    from cmt_core.io import atomic_write, atomic_write_json
    atomic_write_json("out/record.json", {"ok": True})
    atomic_write("out/arrays.npz", lambda fh: np.savez(fh, points=pts))   # any writer of a file object
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any, Callable, Iterator

from .errors import DatasetError

__all__ = (
    "atomic_directory",
    "atomic_write",
    "atomic_write_bytes",
    "atomic_write_json",
    "atomic_write_text",
    "file_mode",
    "in_flight",
    "remove_in_flight",
    "parse_shard",
    "stable_seed",
)


#: temporary files and folders being written now, and inputs a command made for itself and
#: removes when it fails: :func:`remove_in_flight` deletes what is left when the process has
#: to stop at once (a second Ctrl-C, or one the work does not yield to in time)
_IN_FLIGHT: dict[str, bool] = {}


@contextmanager
def in_flight(path: str | os.PathLike, folder: bool = False) -> Iterator[Path]:
    """Name ``path`` as in progress for the duration of the block (see :func:`remove_in_flight`)."""
    key = os.fspath(path)
    _IN_FLIGHT[key] = folder
    try:
        yield Path(path)
    finally:
        _IN_FLIGHT.pop(key, None)


def remove_in_flight() -> list[str]:
    """Delete every path currently in flight; returns those removed (for a hard exit)."""
    removed = []
    for key, folder in list(_IN_FLIGHT.items()):
        try:
            if folder:
                shutil.rmtree(key)
            else:
                os.unlink(key)
            removed.append(key)
        except OSError:
            pass
        _IN_FLIGHT.pop(key, None)
    return removed


def file_mode() -> int:
    """Permission bits of a new regular file under the current umask (``mkstemp`` gives 0600)."""
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def atomic_write(path: str | os.PathLike, write: Callable[[IO[bytes]], Any], *, fsync: bool = False) -> Path:
    """Write ``path`` atomically by calling ``write(fh)`` on a binary file object.

    ``write`` is any writer of an open file: ``lambda fh: np.savez(fh, **arrays)``,
    ``lambda fh: torch.save(blob, fh)``, ``lambda fh: fh.write(data)``. The parent folder
    is created. ``fsync``: flush the data to disk before the rename (for files whose loss
    after a crash costs more than the write). Returns ``path`` as a :class:`Path`.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    with in_flight(tmp):
        try:
            os.fchmod(fd, file_mode())
            with os.fdopen(fd, "wb") as fh:
                write(fh)
                if fsync:
                    fh.flush()
                    os.fsync(fh.fileno())
            os.replace(tmp, path)
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise
    return path


def atomic_write_bytes(path: str | os.PathLike, data: bytes, *, fsync: bool = False) -> Path:
    """Write ``data`` to ``path`` atomically (see :func:`atomic_write`)."""
    return atomic_write(path, lambda fh: fh.write(data), fsync=fsync)


def atomic_write_text(path: str | os.PathLike, text: str, *, fsync: bool = False) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically (see :func:`atomic_write`)."""
    return atomic_write_bytes(path, text.encode("utf-8"), fsync=fsync)


def atomic_write_json(path: str | os.PathLike, doc: Any, *, indent: int | None = 1, sort_keys: bool = False) -> Path:
    """Write ``doc`` as JSON (and a final newline) to ``path`` atomically."""
    return atomic_write_text(path, json.dumps(doc, indent=indent, sort_keys=sort_keys) + "\n")


@contextmanager
def atomic_directory(dest: str | os.PathLike) -> Iterator[Path]:
    """Assemble a folder under a temporary name, then swap it in for ``dest``.

    ``with atomic_directory(out) as tmp: ...`` fills the empty folder ``tmp``
    (``.<name>.<pid>.tmp`` beside ``dest``). When the block ends without error, an existing
    ``dest`` is moved aside, ``tmp`` renamed to ``dest`` and the old one removed, so a reader
    never sees half a folder. When the block raises, ``tmp`` is removed and ``dest`` is
    left as it was.
    """
    dest = Path(dest)
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = dest.with_name(f".{dest.name}.{os.getpid()}.tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    with in_flight(tmp, folder=True):
        try:
            yield tmp
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
    old = None
    if dest.exists():
        old = dest.with_name(f".{dest.name}.{os.getpid()}.old")
        shutil.rmtree(old, ignore_errors=True)
        os.replace(dest, old)
    os.replace(tmp, dest)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def parse_shard(text: str | None) -> tuple[int, int] | None:
    """``"K/N"`` (K in 0..N−1) → (K, N); None → None. Raises :class:`DatasetError` otherwise."""
    if text is None:
        return None
    try:
        k, n = (int(x) for x in str(text).split("/"))
    except ValueError:
        raise DatasetError(f"--shard must look like K/N (e.g. 0/4), got {text!r}") from None
    if n < 1 or not 0 <= k < n:
        raise DatasetError(f"--shard {text}: need N ≥ 1 and 0 ≤ K < N (shards are numbered from 0)")
    return k, n


def stable_seed(*parts) -> int:
    """A 31-bit seed from any printable parts (SHA-256; stable across runs and machines)."""
    h = hashlib.sha256("\x1f".join(str(p) for p in parts).encode()).digest()
    return int.from_bytes(h[:4], "little") & 0x7FFFFFFF
