"""ObjectMaps: the maps of B grasps on one object, one type from end to end.

Maps computed from a hand (:func:`~cmt_core.maps.compute_maps`), sampled by the transfer
model (:meth:`~cmt_core.diffusion.CascadedTransferModel.sample`), read from a maps file
(:func:`load_maps`) or made by a user's own predictor are all an :class:`ObjectMaps`; the
robust filter, the recovery targets and the files take it as it is. Which maps it can
hold is the table of :mod:`cmt_core.maps.kinds`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable, Iterable, Mapping

import numpy as np
import torch
from torch import Tensor

from .io import MapsFileError, read_maps_file, write_maps_file
from .kinds import MAP_KINDS, REQUIRED_MAPS, map_kind

#: by-products that travel with the maps of a grasp but are no map of their own: the
#: aligned distance and its nearest hand point (maps from a hand), the part probabilities
#: (maps sampled by the model)
EXTRA_NAMES = ("distance", "nearest", "part_probs")
#: entries of a maps file about the object rather than the grasps
OBJECT_KEYS = ("points", "normals")


class ObjectMaps:
    """The maps of B grasps on one object of N points, object frame.

    ``ObjectMaps(contact, part=None, direction=None, **other_kinds)``: contact (B, N) in
    [0, 1], part (B, N) int64 canonical part ids, direction (B, N, 3) unit vectors towards
    the part centre, and any kind registered in :data:`~cmt_core.maps.kinds.MAP_KINDS` by its
    name; part and direction are None for contact-only maps. ``extras``: per-grasp
    by-products (:data:`EXTRA_NAMES`), selected and concatenated with the maps but never
    written. ``points`` and ``normals`` (N, 3): the object points the maps lie on, when
    known; ``info``: the rest of a maps file (the hand and object names, a transfer's
    template arrays), written back by :meth:`save`.

    ``maps[i]`` / ``maps[a:b]`` / ``maps[index_tensor]`` select grasps; ``maps["contact"]``
    and ``maps.contact`` read one map by name (None where absent).
    """

    def __init__(
        self,
        contact: Tensor,
        part: Tensor | None = None,
        direction: Tensor | None = None,
        *,
        extras: Mapping[str, Tensor] | None = None,
        points: Tensor | None = None,
        normals: Tensor | None = None,
        info: Mapping[str, Any] | None = None,
        **kinds: Tensor | None,
    ):
        given = {"contact": contact, "part": part, "direction": direction, **kinds}
        unknown = [k for k in given if k not in MAP_KINDS]
        if unknown:
            raise ValueError(f"unknown map {unknown[0]!r}; the map kinds are {', '.join(MAP_KINDS)}")
        if contact is None:
            raise ValueError("maps need a contact map")
        shape = tuple(contact.shape)
        if len(shape) != 2:
            raise ValueError(f"the contact map must be (B, N), got shape {shape}")
        maps: dict[str, Tensor] = {}
        for name, kind in MAP_KINDS.items():  # table order
            x = given.get(name)
            if x is None:
                continue
            want = (*shape, *kind.point_shape)
            if tuple(x.shape) != want:
                raise ValueError(f"{name} map has shape {tuple(x.shape)}, expected {want} (the contact map is {shape})")
            maps[name] = x
        extras = dict(extras or {})
        for name, x in extras.items():
            if tuple(x.shape[:2]) != shape:
                raise ValueError(f"{name} has shape {tuple(x.shape)}, the contact map {shape}")
        for name, x in (("points", points), ("normals", normals)):
            if x is not None and tuple(x.shape) != (shape[1], 3):
                raise ValueError(f"{name} have shape {tuple(x.shape)}, expected ({shape[1]}, 3)")
        self.__dict__.update(_maps=maps, extras=extras, points=points, normals=normals, info=dict(info or {}))

    # ------------------------------------------------------------------ reading
    def __getattr__(self, name: str):
        d = self.__dict__
        if "_maps" in d:
            if name in MAP_KINDS:
                return d["_maps"].get(name)
            if name in d["extras"] or name in EXTRA_NAMES:
                return d["extras"].get(name)
        raise AttributeError(f"{type(self).__name__} has no attribute {name!r}")

    def __setattr__(self, name, value):
        raise AttributeError("ObjectMaps is read-only; use with_maps() for a changed copy")

    @property
    def names(self) -> tuple[str, ...]:
        """The maps present, in table order."""
        return tuple(self._maps)

    @property
    def batch_size(self) -> int:
        return int(self._maps["contact"].shape[0])

    @property
    def num_points(self) -> int:
        return int(self._maps["contact"].shape[-1])

    @property
    def has_parts(self) -> bool:
        """Both the part and the direction map are present (else: contact-only)."""
        return "part" in self._maps and "direction" in self._maps

    def items(self) -> Iterable[tuple[str, Tensor]]:
        """(name, map) of the maps present, in table order."""
        return self._maps.items()

    def __contains__(self, name: str) -> bool:
        return name in self._maps

    #: not iterable: ``names`` and ``items()`` list the maps, ``maps[i]`` selects grasps
    __iter__ = None

    def __getitem__(self, index):
        """Select grasps, e.g. ``maps[0:1]`` (keeps the batch dimension for slices), or read
        a map by name (``maps["contact"]``; None for a kind that is absent)."""
        if isinstance(index, str):
            if index in MAP_KINDS:
                return self._maps.get(index)
            if index in ("distance", "nearest"):
                return self.extras.get(index)
            raise KeyError(index)
        return self.apply(lambda x: x[index])

    def __repr__(self) -> str:
        maps = ", ".join(f"{k} {tuple(v.shape)}" for k, v in self._maps.items())
        return f"ObjectMaps({maps}{', with points' if self.points is not None else ''})"

    # ------------------------------------------------------------------ changed copies
    def with_maps(self, **changes) -> "ObjectMaps":
        """A copy with maps replaced by name (None removes one); extras, points and info kept."""
        maps = {**self._maps, **changes}
        return ObjectMaps(**{k: v for k, v in maps.items()}, extras=self.extras, points=self.points,
                          normals=self.normals, info=self.info)

    def apply(self, fn: Callable[[Tensor], Tensor]) -> "ObjectMaps":
        """``fn`` applied to every per-grasp tensor (maps and extras); points and info kept."""
        return ObjectMaps(**{k: fn(v) for k, v in self._maps.items()},
                          extras={k: fn(v) for k, v in self.extras.items()},
                          points=self.points, normals=self.normals, info=self.info)

    def detach(self) -> "ObjectMaps":
        return self.apply(lambda x: x.detach())

    def to(self, device, dtype: torch.dtype | None = None) -> "ObjectMaps":
        """On ``device``; with ``dtype``, the floating maps in that dtype (integer maps stay)."""

        def move(x: Tensor) -> Tensor:
            return x.to(device, dtype) if dtype is not None and x.is_floating_point() else x.to(device)

        out = self.apply(move)
        pts = None if self.points is None else move(self.points)
        nrm = None if self.normals is None else move(self.normals)
        return ObjectMaps(**out._maps, extras=out.extras, points=pts, normals=nrm, info=self.info)

    def cpu(self) -> "ObjectMaps":
        return self.to("cpu")

    def repeat_each(self, times: int) -> "ObjectMaps":
        """Each grasp's maps repeated ``times`` times consecutively (for restarts)."""
        return self.apply(lambda x: x.repeat_interleave(times, dim=0))

    def tidied(self) -> "ObjectMaps":
        """Each map as its kind tidies it for use (contact clamped to [0, 1], unit directions)."""
        return self.with_maps(**{k: map_kind(k).tidy(v) for k, v in self._maps.items()})

    def problems(self) -> list[str]:
        """What is wrong with the values of the maps present, one sentence per map."""
        out = []
        for name, x in self._maps.items():
            why = map_kind(name).check(x)
            if why:
                out.append(f"{name} map {why}")
        return out

    @classmethod
    def cat(cls, parts) -> "ObjectMaps":
        """Concatenate along the batch; the maps and extras present in the first are kept."""
        parts = list(parts)
        if not parts:
            raise ValueError("no maps to concatenate")
        first = parts[0]
        return cls(**{k: torch.cat([p[k] for p in parts]) for k in first.names},
                   extras={k: torch.cat([p.extras[k] for p in parts]) for k in first.extras},
                   points=first.points, normals=first.normals, info=first.info)

    # ------------------------------------------------------------------ arrays and files
    def arrays(self) -> dict[str, np.ndarray]:
        """NumPy arrays of the maps present, by name (for files and plots)."""
        return {k: v.detach().cpu().numpy() for k, v in self._maps.items()}

    def save(self, path: str | Path, **extra) -> Path:
        """Write a maps file (docs/maps_file.md) atomically: the maps, the object's points
        and normals when known, ``info``, then ``extra`` arrays. Returns the path."""
        entries: dict[str, Any] = self.arrays()
        for name in OBJECT_KEYS:
            if getattr(self, name) is not None:
                entries[name] = getattr(self, name)
        entries.update(self.info)
        entries.update(extra)
        return write_maps_file(path, entries)

    @classmethod
    def from_arrays(cls, entries: Mapping[str, Any], where: str = "maps") -> "ObjectMaps":
        """From checked file entries (:func:`~cmt_core.maps.io.read_maps_file`): the maps by
        kind, the object's points and normals, the rest kept as ``info``."""
        maps = {}
        for name, kind in MAP_KINDS.items():
            if name in entries:
                try:
                    maps[name] = kind.stored(np.asarray(entries[name]))
                except ValueError as exc:
                    raise MapsFileError(f"{where}: {exc}") from exc
        for name in REQUIRED_MAPS:
            if name not in maps:
                raise MapsFileError(f"{where}: missing array {name!r}")
        obj = {k: torch.as_tensor(np.asarray(entries[k], dtype=np.float32)) for k in OBJECT_KEYS if k in entries}
        info = {k: v for k, v in entries.items() if k not in maps and k not in obj}
        try:
            return cls(**maps, points=obj.get("points"), normals=obj.get("normals"), info=info)
        except ValueError as exc:
            raise MapsFileError(f"{where}: {exc}") from exc

    @classmethod
    def from_batch(cls, batch: Mapping[str, Any], side: str) -> "ObjectMaps":
        """The ``side`` ("template" or "target") maps of a map-pair batch
        (:func:`~cmt_core.diffusion.data.collate_map_pairs`: keys ``<side>_<map>``)."""
        return cls(**{k: batch[f"{side}_{k}"] for k in MAP_KINDS if f"{side}_{k}" in batch})


def load_maps(path: str | Path) -> ObjectMaps:
    """Read and check a maps file (docs/maps_file.md) as :class:`ObjectMaps`; raises
    :class:`~cmt_core.maps.io.MapsFileError` naming what is wrong."""
    return ObjectMaps.from_arrays(read_maps_file(path), str(path))
