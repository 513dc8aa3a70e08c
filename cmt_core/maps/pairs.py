"""Map pairs: a template's maps and a target's maps for one task, in memory and in files.

What ``cmt data build`` writes and the transfer model trains on (the reader is
:class:`cmt_core.diffusion.data.MapPairDataset`). Shape letters: n template points, N target
points.

A pair holds ``template_points`` (n, 3) and ``target_points`` (N, 3) float32 (metres,
object-centred), and for each map kind the model diffuses (:func:`~cmt_core.maps.kinds.modelled_names`:
contact, part, direction) ``template_<map>`` (n ...) and ``target_<map>`` (N ...) in the
kind's stored dtype; plus ``task_text`` (one task description; files hold a 1-D string array
of one or more) and optionally ``target_object`` / ``template_object`` (0-d strings; without
``target_object`` the file name stem is the object id). One ``.npz`` per pair (``numpy.savez``,
no pickles).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
import torch

from ..errors import CmtError
from ..io import atomic_write
from .kinds import map_kind, modelled_names

SIDES = ("template", "target")
TEXT_KEY = "task_text"
OBJECT_KEYS = ("target_object", "template_object")


class MapPairError(CmtError, ValueError):
    """A map pair (in memory or in a file) is malformed."""


def pair_keys() -> tuple[str, ...]:
    """The array keys of a pair: each side's points, then its maps in cascade order."""
    return tuple(f"{side}_{name}" for side in SIDES for name in ("points", *modelled_names()))


#: the array keys of a pair of the built-in maps (:func:`pair_keys` follows the table)
ARRAY_KEYS: tuple[str, ...] = pair_keys()


def pair_shapes(n: int) -> dict[str, tuple[int, ...]]:
    """The shape of each array key of a pair whose clouds have ``n`` points."""
    out = {}
    for side in SIDES:
        out[f"{side}_points"] = (n, 3)
        for name in modelled_names():
            out[f"{side}_{name}"] = (n, *map_kind(name).point_shape)
    return out


def _check_side(side: str, sample: Mapping[str, Any], where: str) -> None:
    pts = torch.as_tensor(sample[f"{side}_points"])
    names = modelled_names()
    maps = {m: torch.as_tensor(sample[f"{side}_{m}"]) for m in names}
    if pts.dim() != 2 or pts.shape[1] != 3:
        raise MapPairError(f"{where}: {side}_points must be (n, 3), got {tuple(pts.shape)}")
    n = pts.shape[0]
    if n < 1:
        raise MapPairError(f"{where}: {side}_points is empty")
    want = {m: (n, *map_kind(m).point_shape) for m in names}
    if any(tuple(maps[m].shape) != want[m] for m in names):
        expected = ", ".join(f"{m} {want[m]}" for m in names)
        got = ", ".join(str(tuple(maps[m].shape)) for m in names)
        raise MapPairError(f"{where}: {side} maps must be {expected}; got {got}")
    if not bool(torch.isfinite(pts).all()):
        raise MapPairError(f"{where}: {side}_points has NaN or infinite values")
    for m in names:
        why = map_kind(m).check(maps[m])
        if why:
            raise MapPairError(f"{where}: {side}_{m} {why}")
    if float(pts.abs().max()) > 10.0:
        raise MapPairError(f"{where}: {side}_points reach {float(pts.abs().max()):.3g}; points must be in metres, object-centred")


def validate_map_pair(sample: Mapping[str, Any], where: str = "map pair") -> None:
    """Raise :class:`MapPairError` naming what is wrong with ``sample``'s arrays."""
    keys = pair_keys()
    missing = [k for k in keys if k not in sample]
    if missing:
        raise MapPairError(f"{where}: missing keys {missing}; a map pair has {list(keys)} and {TEXT_KEY!r}")
    for side in SIDES:
        _check_side(side, sample, where)


def make_map_pair(
    template_points: Any,
    template_contact: Any,
    template_part: Any,
    template_direction: Any,
    target_points: Any,
    target_contact: Any,
    target_part: Any,
    target_direction: Any,
    task_text: str,
    target_object: str = "",
    **other_maps: Any,
) -> dict[str, Any]:
    """Validate and convert one pair to the in-memory form (tensors; see the module docstring).

    Accepts tensors or arrays; each map is tidied as its kind says (directions renormalised
    to unit length, contact clamped to [0, 1]). ``other_maps``: ``template_<map>`` and
    ``target_<map>`` of further registered kinds.
    """
    given = {
        "template_points": template_points, "template_contact": template_contact, "template_part": template_part,
        "template_direction": template_direction, "target_points": target_points, "target_contact": target_contact,
        "target_part": target_part, "target_direction": target_direction, **other_maps,
    }
    sample: dict[str, Any] = {}
    for key in pair_keys():
        if key not in given:
            raise MapPairError(f"map pair: missing {key}")
        side, name = key.split("_", 1)
        if name == "points":
            sample[key] = torch.as_tensor(np.asarray(given[key]), dtype=torch.float32)
            continue
        try:
            sample[key] = map_kind(name).stored(np.asarray(given[key]))
        except ValueError as exc:
            raise MapPairError(f"{name} maps must hold whole part ids" if name == "part" else str(exc)) from exc
    validate_map_pair(sample)
    for side in SIDES:
        for name in modelled_names():
            key = f"{side}_{name}"
            sample[key] = map_kind(name).tidy(sample[key])
    if not isinstance(task_text, str) or not task_text.strip():
        raise MapPairError("task_text must be a non-empty string")
    sample[TEXT_KEY] = task_text
    sample["target_object"] = str(target_object)
    return sample


def write_map_pair(
    path: str | Path,
    sample: Mapping[str, Any],
    texts: Sequence[str] | None = None,
    *,
    template_object: str = "",
) -> Path:
    """Write one pair as ``.npz`` in the documented layout (no pickles), atomically.

    ``texts``: all descriptions of the task (default: ``[sample["task_text"]]``).
    """
    validate_map_pair(sample, str(path))
    texts = list(texts) if texts is not None else [str(sample[TEXT_KEY])]
    if not texts or any(not isinstance(t, str) or not t.strip() for t in texts):
        raise MapPairError("texts must be non-empty strings")
    arrays: dict[str, np.ndarray] = {}
    for key in pair_keys():
        value = np.asarray(torch.as_tensor(sample[key]).numpy())
        name = key.split("_", 1)[1]
        dtype = np.float32 if name == "points" or map_kind(name).is_float else np.int64
        arrays[key] = value.astype(dtype)
    arrays[TEXT_KEY] = np.asarray(texts, dtype=np.str_)
    arrays["target_object"] = np.asarray(str(sample.get("target_object", "")), dtype=np.str_)
    arrays["template_object"] = np.asarray(template_object, dtype=np.str_)
    return atomic_write(path, lambda fh: np.savez(fh, **arrays))


def pair_dtype(key: str) -> torch.dtype:
    """The tensor dtype of array ``key`` of a pair."""
    name = key.split("_", 1)[1]
    return torch.float32 if name == "points" else map_kind(name).dtype


__all__ = ["ARRAY_KEYS", "MapPairError", "OBJECT_KEYS", "TEXT_KEY", "make_map_pair", "pair_dtype", "pair_keys",
           "pair_shapes", "validate_map_pair", "write_map_pair"]
