"""The shared file helpers: atomic files and folders, shards, stable seeds."""

from __future__ import annotations

import json
import os
import stat

import numpy as np
import pytest

from cmt_core.errors import CmtError
from cmt_core.io import (
    atomic_directory,
    atomic_write,
    atomic_write_bytes,
    atomic_write_json,
    atomic_write_text,
    file_mode,
    parse_shard,
    stable_seed,
)


def _leftovers(folder):
    return sorted(p.name for p in folder.rglob("*") if ".tmp" in p.name or ".old" in p.name)


def test_atomic_writes_round_trip_with_the_umask_mode(tmp_path):
    text = atomic_write_text(tmp_path / "a" / "b.txt", "héllo\n")
    assert text.read_text(encoding="utf-8") == "héllo\n"
    assert atomic_write_bytes(tmp_path / "c.bin", b"\x00\x01").read_bytes() == b"\x00\x01"
    doc = {"b": 1, "a": [1, 2]}
    path = atomic_write_json(tmp_path / "d.json", doc, sort_keys=True)
    assert json.loads(path.read_text()) == doc and path.read_text().endswith("\n")
    arrays = atomic_write(tmp_path / "e.npz", lambda fh: np.savez(fh, x=np.arange(3)), fsync=True)
    with np.load(arrays) as z:
        assert z["x"].tolist() == [0, 1, 2]
    for p in (text, path, arrays):
        assert stat.S_IMODE(os.stat(p).st_mode) == file_mode()
    assert _leftovers(tmp_path) == []


def test_a_failed_write_keeps_the_old_file_and_no_temporary(tmp_path):
    path = atomic_write_text(tmp_path / "keep.txt", "old")

    def broken(fh):
        fh.write(b"half")
        raise RuntimeError("writer failed")

    with pytest.raises(RuntimeError, match="writer failed"):
        atomic_write(path, broken)
    assert path.read_text() == "old"
    assert _leftovers(tmp_path) == []


def test_atomic_directory_swaps_in_a_complete_folder(tmp_path):
    dest = tmp_path / "model"
    with atomic_directory(dest) as tmp:
        (tmp / "a.txt").write_text("1")
        assert not dest.exists()
    assert (dest / "a.txt").read_text() == "1"
    with atomic_directory(dest) as tmp:
        (tmp / "b.txt").write_text("2")
    assert sorted(p.name for p in dest.iterdir()) == ["b.txt"]
    with pytest.raises(ValueError):
        with atomic_directory(dest) as tmp:
            (tmp / "c.txt").write_text("3")
            raise ValueError("stop")
    assert sorted(p.name for p in dest.iterdir()) == ["b.txt"]
    assert _leftovers(tmp_path) == []


def test_shards_and_seeds():
    assert parse_shard(None) is None
    assert parse_shard("0/1") == (0, 1) and parse_shard("3/4") == (3, 4)
    for bad in ("4/4", "-1/2", "1", "a/b", "0/0"):
        with pytest.raises(CmtError, match="shard"):
            parse_shard(bad)
    s = stable_seed(0, "template", "mug/hold_handle/shadowhand", "mug_0000")
    assert s == stable_seed(0, "template", "mug/hold_handle/shadowhand", "mug_0000")
    assert 0 <= s < 2**31 and s != stable_seed(1, "template", "mug/hold_handle/shadowhand", "mug_0000")
