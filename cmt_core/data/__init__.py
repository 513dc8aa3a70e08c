"""Data for cmt: generated category-level objects and their grasping tasks.

- :mod:`cmt_core.data.categories` — the paper's 24 CapGrasp categories (16 seen, 8 unseen)
  as seeded generators of watertight, part-labelled meshes in metres.
- :mod:`cmt_core.data.tasks` — 2–4 tasks per category, each the set of parts the hand may
  touch, with paraphrased task texts.
- :mod:`cmt_core.data.dataset` — the training-set builder (``cmt data build``), with its
  :mod:`~cmt_core.data.profiles`, folder :mod:`~cmt_core.data.layout`,
  :mod:`~cmt_core.data.ground_truth` grasps and :mod:`~cmt_core.data.manifest`.

Importing this package is cheap: the submodules (numpy, trimesh, manifold3d) load on first
use, e.g. ``from cmt_core.data import generate`` or ``cmt_core.data.find_task(...)``.
"""

from __future__ import annotations

import importlib

_LAZY = {
    "CATEGORIES": "categories",
    "CategorySpec": "categories",
    "LabelledMesh": "categories",
    "UnknownCategoryError": "categories",
    "category_names": "categories",
    "generate": "categories",
    "get_category": "categories",
    "load_labelled": "categories",
    "TASKS": "tasks",
    "Task": "tasks",
    "UnknownTaskError": "tasks",
    "find_task": "tasks",
    "tasks_for": "tasks",
    "validate_tasks": "tasks",
}

__all__ = sorted(_LAZY)


def __getattr__(name: str):
    if name in _LAZY:
        module = importlib.import_module(f".{_LAZY[name]}", __name__)
        return getattr(module, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(list(globals()) + __all__)
