"""Training pairs for the transfer model: a template's maps and a target's maps, one task.

Shape letters: n template points, N target points, J = 16 canonical parts.

A **map pair** is a dict of tensors (what :class:`MapPairDataset` yields, unbatched): each
side's points and maps, ``task_text`` and ``target_object``; its keys, shapes and files are
those of :mod:`cmt_core.maps.pairs` (``write_map_pair`` writes exactly that layout).
:class:`MapPairDataset` takes a directory (every ``**/*.npz`` under it, sorted; other files
such as a builder's ``manifest.json`` are ignored), one ``.npz`` path, or a list of paths.

**Point counts.** With ``num_points`` set, each access resamples both clouds to that many
points (a random subset; with replacement only where a cloud has fewer points), so pairs
of any size batch together. Randomness is a pure function of ``(seed, epoch, index)``:
the same epoch gives the same samples, which makes resumed training reproducible.
"""

from __future__ import annotations

import hashlib
import math
import re
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
import torch
from torch import Tensor
from torch.utils.data import Dataset

from ..maps.pairs import (  # noqa: F401  (the pair format, read here)
    ARRAY_KEYS,
    OBJECT_KEYS,
    TEXT_KEY,
    MapPairError,
    make_map_pair,
    pair_dtype,
    pair_keys,
    validate_map_pair,
    write_map_pair,
)


def find_map_pair_files(source: str | Path | Sequence[str | Path]) -> list[Path]:
    """``.npz`` files of a directory (recursive, sorted), one file, or a list of either
    (directories expanded in place, order kept, duplicates dropped)."""
    if isinstance(source, (str, Path)):
        root = Path(source)
        if root.is_dir():
            files = sorted(p for p in root.glob("**/*.npz") if p.is_file())
            if not files:
                raise MapPairError(f"no .npz map pairs under {str(root)!r}; build them with `cmt data build`")
            return files
        if root.is_file():
            return [root]
        raise MapPairError(f"{str(root)!r} does not exist")
    files: list[Path] = []
    for entry in source:
        p = Path(entry)
        if p.is_dir():
            files.extend(find_map_pair_files(p))
        elif p.is_file():
            files.append(p)
        else:
            raise MapPairError(f"map pair file or folder {str(p)!r} does not exist")
    if not files:
        raise MapPairError("no map pair files given")
    return list(dict.fromkeys(files))


def _resample(n: int, num: int | None, rng: np.random.Generator) -> np.ndarray | None:
    if num is None or num == n:
        return None
    if n >= num:
        return np.sort(rng.choice(n, size=num, replace=False))
    return np.concatenate([np.arange(n), rng.choice(n, size=num - n, replace=True)])


def rotate_about_up(pair: dict[str, Any], angle: float) -> dict[str, Any]:
    """The same rotation by ``angle`` (radians) about the up axis (+z) applied to both
    clouds and both direction maps: the pair stays a valid pair (contact and part maps are
    per point and do not change)."""
    c, s = math.cos(angle), math.sin(angle)
    rot = torch.tensor([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]], dtype=torch.float32)
    out = dict(pair)
    for side in ("template", "target"):
        for name in ("points", "direction"):
            key = f"{side}_{name}"
            out[key] = pair[key] @ rot.T
    return out


class PairSource(Dataset):
    """Shared resampling (and, for training, augmentation) over some way of fetching raw pairs.

    ``yaw``: training accesses rotate the whole pair about the up axis by an angle drawn
    uniformly from [−yaw, yaw] radians (:func:`rotate_about_up`); 0 turns it off.
    """

    def __init__(self, num_points: int | None, seed: int, train: bool, yaw: float = 0.0):
        self.num_points = num_points
        self.seed = int(seed)
        self.train = train
        self.yaw = float(yaw)
        self.epoch = 0

    def set_epoch(self, epoch: int) -> None:
        """Select the randomness of an epoch (resampling, text choice)."""
        self.epoch = int(epoch)

    def _raw(self, index: int) -> tuple[dict[str, np.ndarray], list[str], str]:  # pragma: no cover
        raise NotImplementedError

    def object_id(self, index: int) -> str:  # pragma: no cover
        raise NotImplementedError

    def template_id(self, index: int) -> str:
        """Template object id of pair ``index`` ("" where the pair does not say)."""
        return ""

    def __getitem__(self, index: int) -> dict[str, Any]:
        arrays, texts, obj = self._raw(index)
        rng = np.random.default_rng([self.seed, self.epoch if self.train else 0, int(index)])
        out: dict[str, Any] = {}
        for side in ("template", "target"):
            pick = _resample(arrays[f"{side}_points"].shape[0], self.num_points, rng)
            for key in (k for k in pair_keys() if k.startswith(side + "_")):
                value = arrays[key] if pick is None else arrays[key][pick]
                out[key] = torch.from_numpy(np.ascontiguousarray(value)).to(pair_dtype(key))
        out["task_text"] = texts[int(rng.integers(len(texts)))] if self.train else texts[0]
        out["target_object"] = obj
        if self.train and self.yaw > 0:
            out = rotate_about_up(out, float(rng.uniform(-self.yaw, self.yaw)))
        return out


class MapPairDataset(PairSource):
    """Map pairs read from ``.npz`` files (see the module docstring for the layout).

    ``source``: a directory (all ``**/*.npz``), a file, or a list of files.
    ``num_points``: resample both clouds to this many points (None: as stored).
    ``train``: random resampling and text choice per epoch; else deterministic.
    """

    def __init__(
        self,
        source: str | Path | Sequence[str | Path],
        num_points: int | None = None,
        *,
        seed: int = 0,
        train: bool = True,
        yaw: float = 0.0,
    ):
        super().__init__(num_points, seed, train, yaw)
        self.files = find_map_pair_files(source)
        self._ids: dict[int, tuple[str, str]] = {}

    def __len__(self) -> int:
        return len(self.files)

    def _raw(self, index: int) -> tuple[dict[str, np.ndarray], list[str], str]:
        path = self.files[index]
        try:
            with np.load(path, allow_pickle=False) as z:
                keys = pair_keys()
                missing = [k for k in keys + (TEXT_KEY,) if k not in z.files]
                if missing:
                    raise MapPairError(
                        f"{str(path)!r}: missing keys {missing}; a map pair file has "
                        f"{list(keys) + [TEXT_KEY]}. Point the reader at the folder of "
                        "map pairs only (for a `cmt data build` folder: DIR/pairs)"
                    )
                arrays = {k: z[k] for k in keys}
                texts = [str(t) for t in np.atleast_1d(z[TEXT_KEY])]
                obj = str(z["target_object"]) if "target_object" in z.files else ""
        except (OSError, ValueError, EOFError) as exc:
            if isinstance(exc, MapPairError):
                raise
            raise MapPairError(f"{str(path)!r} is not a readable map pair .npz ({exc})") from exc
        if not texts or not all(t.strip() for t in texts):
            raise MapPairError(f"{str(path)!r}: task_text must hold at least one non-empty description")
        validate_map_pair({k: torch.from_numpy(np.asarray(v)) for k, v in arrays.items()}, str(path))
        return arrays, texts, obj or path.stem

    def _object_ids(self, index: int) -> tuple[str, str]:
        if index not in self._ids:
            path = self.files[index]
            with np.load(path, allow_pickle=False) as z:
                target = str(z["target_object"]) if "target_object" in z.files else ""
                template = str(z["template_object"]) if "template_object" in z.files else ""
            self._ids[index] = (target or path.stem, template)
        return self._ids[index]

    def object_id(self, index: int) -> str:
        """Target object id of pair ``index`` (``target_object`` key, else the file stem)."""
        return self._object_ids(index)[0]

    def template_id(self, index: int) -> str:
        """Template object id of pair ``index`` (``template_object`` key, else "")."""
        return self._object_ids(index)[1]


class InMemoryMapPairs(PairSource):
    """Map pairs held in memory (e.g. from :func:`make_map_pair`), same behaviour as files.

    Each pair may carry ``task_text`` as a string or a list of strings.
    """

    def __init__(self, pairs: Sequence[Mapping[str, Any]], num_points: int | None = None, *, seed: int = 0, train: bool = True,
                 yaw: float = 0.0):
        super().__init__(num_points, seed, train, yaw)
        self.pairs = []
        for i, pair in enumerate(pairs):
            validate_map_pair(pair, f"pair {i}")
            texts = pair.get(TEXT_KEY)
            texts = [texts] if isinstance(texts, str) else list(texts or [])
            if not texts:
                raise MapPairError(f"pair {i}: needs a task_text")
            arrays = {k: np.asarray(torch.as_tensor(pair[k]).numpy()) for k in pair_keys()}
            self.pairs.append((arrays, texts, str(pair.get("target_object", "")) or f"pair-{i}"))
        self.templates = [str(pair.get("template_object", "")) for pair in pairs]

    def __len__(self) -> int:
        return len(self.pairs)

    def _raw(self, index: int) -> tuple[dict[str, np.ndarray], list[str], str]:
        return self.pairs[index]

    def object_id(self, index: int) -> str:
        return self.pairs[index][2]

    def template_id(self, index: int) -> str:
        return self.templates[index]


def collate_map_pairs(samples: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Stack pairs into a batch: arrays gain a leading B; texts and ids become lists."""
    if not samples:
        raise MapPairError("cannot collate an empty batch")
    batch: dict[str, Any] = {}
    for key in pair_keys():
        shapes = {tuple(s[key].shape) for s in samples}
        if len(shapes) > 1:
            raise MapPairError(
                f"pairs in a batch differ in {key} shape {sorted(shapes)}; set num_points so the "
                "dataset resamples every cloud to one size"
            )
        batch[key] = torch.stack([torch.as_tensor(s[key]) for s in samples])
    batch["task_text"] = [str(s["task_text"]) for s in samples]
    batch["target_object"] = [str(s.get("target_object", "")) for s in samples]
    return batch


def split_by_object(dataset: PairSource, val_fraction: float, seed: int = 0,
                    pattern: str | None = None) -> tuple[list[int], list[int]]:
    """Train / validation indices with whole objects held out.

    The held-out objects: those whose id matches the regular expression ``pattern``
    (e.g. ``"_000[78]$"``: instances 7 and 8 of every category), else about
    ``val_fraction`` of the distinct target objects (at least one when there are two or
    more, chosen by a seeded hash so the split is stable). A training pair touches no
    held-out object, as target or as template; a validation pair has a held-out target and
    a template that is not held out (a known template, a novel object). With a single object
    and no pattern there is nothing to hold out: both lists are all pairs.
    """
    ids = [dataset.object_id(i) for i in range(len(dataset))]
    templates = [dataset.template_id(i) for i in range(len(dataset))]
    objects = sorted(set(ids))
    if pattern:
        regex = re.compile(pattern)
        held = {o for o in set(ids) | set(templates) if o and regex.search(o)}
    else:
        if len(objects) < 2 or val_fraction <= 0:
            every = list(range(len(dataset)))
            return every, (every if val_fraction > 0 else [])
        ranked = sorted(objects, key=lambda o: hashlib.sha256(f"{seed}:{o}".encode()).hexdigest())
        n_val = min(len(objects) - 1, max(1, round(val_fraction * len(objects))))
        held = set(ranked[:n_val])
    train = [i for i, (o, t) in enumerate(zip(ids, templates)) if o not in held and t not in held]
    val = [i for i, (o, t) in enumerate(zip(ids, templates)) if o in held and t not in held]
    return train, val
