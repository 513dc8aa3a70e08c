"""Where a dataset folder keeps each file, what a work item and an instance are, and the
checks that tell a finished file from a missing or damaged one (a resumed build keeps
files that pass them).

Layout under ``DIR``::

    dataset.json                          settings (a later build must match them)
    objects/<cat>/<cat>_<seed>.ply|.json  labelled meshes
    clouds/<cat>/<cat>_<seed>.npz
    tasks/<cat>.json                      task names, parts, approach, texts
    grasps/<cat>/<task>/<hand>/<object>.json
    maps/<cat>/<task>/<hand>/<object>.npz
    pairs/<cat>/<task>/<hand>/<target>_from_<template>_g<k>.npz   ← ``cmt train --data DIR/pairs``
    items/<cat>__<task>__<hand>.json
    manifest.json
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from ..errors import DatasetError

FORMAT = "cmt-dataset/1"
#: How an item's pairs are formed: every ordered pair of the versions of a template grasp
#: (template instance + targets it was carried to); synthesised target grasps excluded.
PAIRING = "all-ordered-carried/1"
TASK_FREE = "any"  #: task slug of task-free grasps


def task_free_text(category: str) -> str:
    """The task text of task-free grasps of ``category``."""
    return f"grasp the {category.replace('_', ' ')}"


@dataclass
class Instance:
    """One object of the build: generated (category, seed) or a user mesh."""

    category: str
    name: str  #: file stem, unique within the category
    seed: int | None  #: generator seed (None for user meshes)
    labelled_fn: Callable  #: () → LabelledMesh
    tasks_fn: Callable | None = None  #: () → tasks (user meshes); None: the category's tasks
    _cache: dict = field(default_factory=dict)

    def labelled(self):
        if "lm" not in self._cache:
            self._cache["lm"] = self.labelled_fn()
        return self._cache["lm"]


@dataclass(frozen=True)
class WorkItem:
    """One (category, task, hand) of the plan: its template's grasps carried to every target."""

    category: str
    task: object | None  #: a Task, or None (task-free)
    hand: str

    @property
    def task_slug(self) -> str:
        return TASK_FREE if self.task is None else self.task.name

    @property
    def id(self) -> str:
        return f"{self.category}/{self.task_slug}/{self.hand}"

    @property
    def file_stem(self) -> str:
        return f"{self.category}__{self.task_slug}__{self.hand}"


class DatasetLayout:
    """The paths of a dataset folder rooted at ``out`` (see the module docstring)."""

    def __init__(self, out: str | Path):
        self.out = Path(out)

    def settings_path(self) -> Path:
        return self.out / "dataset.json"

    def object_path(self, inst: Instance) -> Path:
        return self.out / "objects" / inst.category / f"{inst.name}.ply"

    def cloud_path(self, inst: Instance) -> Path:
        return self.out / "clouds" / inst.category / f"{inst.name}.npz"

    def tasks_path(self, category: str) -> Path:
        return self.out / "tasks" / f"{category}.json"

    def grasp_path(self, item: WorkItem, inst: Instance) -> Path:
        return self.out / "grasps" / item.category / item.task_slug / item.hand / f"{inst.name}.json"

    def maps_path(self, item: WorkItem, inst: Instance) -> Path:
        return self.out / "maps" / item.category / item.task_slug / item.hand / f"{inst.name}.npz"

    def pair_path(self, item: WorkItem, template: Instance, target: Instance, k: int) -> Path:
        """``pairs/<cat>/<task>/<hand>/<target>_from_<template>_g<k>.npz``."""
        return (self.out / "pairs" / item.category / item.task_slug / item.hand
                / f"{target.name}_from_{template.name}_g{k}.npz")

    def item_path(self, item: WorkItem) -> Path:
        return self.out / "items" / f"{item.file_stem}.json"

    def rel(self, path: Path) -> str:
        """``path`` relative to the folder, with ``/`` separators (as item records store it)."""
        return relative(path, self.out)


def relative(path: Path, start: Path) -> str:
    """``path`` relative to ``start``, with ``/`` separators."""
    return os.path.relpath(path, start).replace(os.sep, "/")


def npz_ok(path: Path, shapes: dict[str, tuple | None]) -> bool:
    """The file loads and holds ``shapes`` (None: any shape; −1 entries: any size), with
    finite floats."""
    if not path.is_file():
        return False
    try:
        with np.load(path, allow_pickle=False) as z:
            for key, shape in shapes.items():
                if key not in z:
                    return False
                if shape is not None:
                    arr = z[key]
                    if arr.ndim != len(shape) or any(s not in (-1, a) for s, a in zip(shape, arr.shape)):
                        return False
                    if arr.dtype.kind == "f" and not np.isfinite(arr).all():
                        return False
        return True
    except Exception:
        return False


def json_ok(path: Path) -> dict | None:
    """The JSON document in ``path``, or None when it is missing or unreadable."""
    try:
        return json.loads(path.read_text())
    except Exception:
        return None


def read_settings(out: str | Path) -> dict:
    """The settings a dataset folder was built with (its ``dataset.json``)."""
    settings = json_ok(Path(out) / "dataset.json")
    if settings is None:
        raise DatasetError(f"{out} is not a dataset folder (no readable dataset.json)")
    return settings
