"""Grasping tasks per object category, with hand-written paraphrased task texts.

A :class:`Task` says which semantic parts of the object the hand may touch (the part names
of :mod:`cmt_core.data.categories`) and, optionally, the side the hand comes from
(``approach``, in the category's canonical frame: ``"+z"`` = from above). Each task has at
least five paraphrases; the paper's CapGrasp annotations average five texts per grasp
(appendix A.4), and training picks one at random.

    from cmt_core.data.tasks import tasks_for, find_task
    find_task("hold the mug by its handle").parts     # ('handle',)
    [t.name for t in tasks_for("mug")]                # ['hold_handle', 'wrap_body', 'pinch_rim']

The table is plain data, shipped as ``tasks.json`` beside this module and read into
:data:`TASKS` on import (:func:`load_task_table` checks its form); :func:`validate_tasks`
checks it against the category table (every part exists, 2–4 tasks per category, ≥ 5
distinct texts each, no text shared between tasks).
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Literal

from ..errors import CmtError

Approach = Literal["+x", "-x", "+y", "-y", "+z", "-z"]
APPROACHES: tuple[str, ...] = ("+x", "-x", "+y", "-y", "+z", "-z")
MIN_TEXTS = 5  #: paraphrases per task, at least
TASKS_PER_CATEGORY = (2, 4)  #: inclusive range of tasks per category


class UnknownTaskError(CmtError, KeyError):
    """A task text or name that matches no task (or, without a category, several)."""

    def __str__(self) -> str:  # KeyError would otherwise quote the message
        return self.args[0]


class TaskDefinitionError(CmtError):
    """The task table is inconsistent with the categories (missing part, too few texts...)."""


@dataclass(frozen=True)
class Task:
    """One way to grasp objects of a category, described by the parts it may touch."""

    category: str  #: category key, e.g. ``"mug"``
    name: str  #: snake_case, unique within the category, e.g. ``"hold_handle"``
    parts: tuple[str, ...]  #: semantic parts the hand may touch (the task's contact region)
    approach: Approach | None  #: side the hand comes from in the object frame, or None (any)
    texts: tuple[str, ...]  #: paraphrased instructions; ``texts[0]`` is the canonical one

    @property
    def key(self) -> str:
        """Globally unique ``"category/name"``."""
        return f"{self.category}/{self.name}"

    @property
    def text(self) -> str:
        return self.texts[0]

    def applies_to(self, present_parts: Iterable[str]) -> bool:
        """True when an instance with ``present_parts`` has every part this task touches
        (a pen without a click button cannot be clicked)."""
        return set(self.parts) <= set(present_parts)


#: The task table shipped with the package: ``{"format": "cmt-tasks/1", "categories":
#: {category: [{"name", "parts", "approach", "texts"}, ...]}}``, in table order.
TASK_TABLE = "tasks.json"
TABLE_FORMAT = "cmt-tasks/1"
_TASK_KEYS = ("name", "parts", "approach", "texts")


def _strings(value, where: str, what: str) -> tuple[str, ...]:
    if not isinstance(value, list) or not value or not all(isinstance(x, str) and x.strip() for x in value):
        raise TaskDefinitionError(f"{where}: {what!r} must be a non-empty list of non-empty strings, got {value!r}")
    return tuple(value)


def parse_task_table(doc, source: str = TASK_TABLE) -> tuple[Task, ...]:
    """The tasks of a task-table document (see :data:`TASK_TABLE`), in table order.

    Checks the document's form: the format tag, one list of task objects per category, each
    with exactly ``name`` (snake_case), ``parts`` and ``texts`` (non-empty lists of
    strings) and ``approach`` (one of :data:`APPROACHES` or null). Raises
    :class:`TaskDefinitionError` naming ``source`` and the entry. Whether the parts exist
    and the texts suffice is :func:`validate_tasks`'s check.
    """
    if not isinstance(doc, dict) or doc.get("format") != TABLE_FORMAT:
        got = doc.get("format") if isinstance(doc, dict) else type(doc).__name__
        raise TaskDefinitionError(f"{source}: not a task table (format {got!r}, expected {TABLE_FORMAT!r})")
    categories = doc.get("categories")
    if not isinstance(categories, dict):
        raise TaskDefinitionError(f"{source}: 'categories' must map each category to a list of tasks")
    tasks: list[Task] = []
    for category, entries in categories.items():
        if not isinstance(entries, list):
            raise TaskDefinitionError(f"{source}: tasks of {category!r} must be a list, got {type(entries).__name__}")
        for i, entry in enumerate(entries):
            where = f"{source}: {category}[{i}]"
            if not isinstance(entry, dict) or set(entry) != set(_TASK_KEYS):
                keys = sorted(entry) if isinstance(entry, dict) else type(entry).__name__
                raise TaskDefinitionError(f"{where}: a task has exactly the keys {list(_TASK_KEYS)}, got {keys}")
            name = entry["name"]
            if not isinstance(name, str) or not re.fullmatch(r"[a-z][a-z0-9_]*", name):
                raise TaskDefinitionError(f"{where}: name {name!r} must be snake_case")
            approach = entry["approach"]
            if approach is not None and approach not in APPROACHES:
                raise TaskDefinitionError(f"{where} ({name}): approach {approach!r} is not one of {APPROACHES} or null")
            tasks.append(Task(category, name, _strings(entry["parts"], where, "parts"), approach,
                              _strings(entry["texts"], where, "texts")))
    return tuple(tasks)


def load_task_table(path: str | os.PathLike | None = None) -> tuple[Task, ...]:
    """Read and check a task table (default: the one shipped, :data:`TASK_TABLE`)."""
    if path is None:
        source = resources.files(__package__).joinpath(TASK_TABLE)
        name = f"{__package__}/{TASK_TABLE}"
    else:
        source = Path(path)
        name = str(path)
    try:
        text = source.read_text(encoding="utf-8")
    except OSError as exc:
        raise TaskDefinitionError(f"cannot read the task table {name}: {exc}") from exc
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise TaskDefinitionError(f"{name} is not valid JSON ({exc})") from exc
    return parse_task_table(doc, name)


#: The task table: 2-4 tasks per category, each with at least five paraphrases.
TASKS: tuple[Task, ...] = load_task_table()


# ----------------------------------------------------------------------------- lookups


def normalize_text(text: str) -> str:
    """Case-, whitespace- and end-punctuation-insensitive form of a task text or name."""
    t = re.sub(r"\s+", " ", str(text).strip().lower())
    return t.rstrip(" .!?")


def all_tasks() -> tuple[Task, ...]:
    return TASKS


def tasks_for(category: str) -> list[Task]:
    """The tasks of ``category`` (raises UnknownCategoryError for an unknown category)."""
    from .categories.registry import get_category

    key = get_category(category).name
    return [t for t in TASKS if t.category == key]


def find_task(text_or_name: str, category: str | None = None) -> Task:
    """The task whose paraphrase, name (``"hold_handle"``) or key (``"mug/hold_handle"``)
    is ``text_or_name``, matched case- and whitespace-insensitively.

    With ``category``, only its tasks are searched. Raises :class:`UnknownTaskError` naming
    the candidate tasks when nothing (or, for a bare name without a category, more than one
    task) matches.
    """
    if category is not None:
        pool = tasks_for(category)
    else:
        pool = list(TASKS)
    q = normalize_text(text_or_name)
    q_name = q.replace(" ", "_").replace("-", "_")
    hits = [t for t in pool if q in (normalize_text(x) for x in t.texts)]
    if not hits:
        hits = [t for t in pool if q_name in (t.name, t.key)]
    if len(hits) == 1:
        return hits[0]
    if len(hits) > 1:
        raise UnknownTaskError(
            f"task {text_or_name!r} matches several tasks: {', '.join(t.key for t in hits)}; "
            "pass category= or use the full 'category/name' key")
    if category is not None:
        listed = "; ".join(f"{t.name} ({t.text!r})" for t in pool)
        raise UnknownTaskError(
            f"no task of {pool[0].category if pool else category!r} matches {text_or_name!r}; "
            f"its tasks are: {listed}")
    raise UnknownTaskError(
        f"no task matches {text_or_name!r}; pass category= to see that category's tasks, or "
        f"use one of the {len(TASKS)} known texts (cmt_core.data.tasks.TASKS)")


def task_texts(category: str | None = None) -> list[tuple[str, Task]]:
    """Every (text, task) pair, for one category or all."""
    pool = tasks_for(category) if category is not None else TASKS
    return [(text, t) for t in pool for text in t.texts]


def validate_tasks(tasks: Sequence[Task] = TASKS,
                   categories: Mapping[str, object] | None = None) -> None:
    """Check ``tasks`` against ``categories`` (default: the category table).

    Raises :class:`TaskDefinitionError` listing every problem: a category without 2–4
    tasks, an unknown category, a task touching a part its category lacks, a bad approach,
    fewer than :data:`MIN_TEXTS` distinct texts, or a text shared by two tasks.
    """
    if categories is None:
        from .categories.registry import CATEGORIES

        categories = CATEGORIES
    problems: list[str] = []
    seen_text: dict[str, str] = {}
    names: set[str] = set()
    for t in tasks:
        spec = categories.get(t.category)
        if spec is None:
            problems.append(f"{t.key}: unknown category {t.category!r}")
            continue
        parts = tuple(getattr(spec, "parts"))
        missing = [p for p in t.parts if p not in parts]
        if not t.parts:
            problems.append(f"{t.key}: touches no parts")
        if missing:
            problems.append(f"{t.key}: parts {missing} are not parts of {t.category} {parts}")
        if t.approach is not None and t.approach not in APPROACHES:
            problems.append(f"{t.key}: approach {t.approach!r} is not one of {APPROACHES} or None")
        if t.key in names:
            problems.append(f"{t.key}: duplicate task name")
        names.add(t.key)
        distinct = {normalize_text(x) for x in t.texts}
        if len(distinct) < MIN_TEXTS:
            problems.append(f"{t.key}: {len(distinct)} distinct texts, need at least {MIN_TEXTS}")
        for x in distinct:
            if x in seen_text and seen_text[x] != t.key:
                problems.append(f"{t.key}: text {x!r} is also a text of {seen_text[x]}")
            seen_text[x] = t.key
    lo, hi = TASKS_PER_CATEGORY
    for cat in categories:
        n = sum(1 for t in tasks if t.category == cat)
        if not lo <= n <= hi:
            problems.append(f"{cat}: {n} tasks, expected {lo}-{hi}")
    if problems:
        raise TaskDefinitionError("task table problems:\n  " + "\n  ".join(problems))
