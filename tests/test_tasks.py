"""Tests of the task table and its lookups."""

from __future__ import annotations

import dataclasses

import pytest

from cmt_core.data.categories import CATEGORIES, UnknownCategoryError, generate
from cmt_core.data.tasks import (
    MIN_TEXTS,
    TASKS,
    Task,
    TaskDefinitionError,
    UnknownTaskError,
    find_task,
    normalize_text,
    tasks_for,
    validate_tasks,
)

CATS = [pytest.param(n, id=n) for n in CATEGORIES]
TASK_PARAMS = [pytest.param(t, id=t.key) for t in TASKS]


def test_table_is_valid():
    validate_tasks()


@pytest.mark.parametrize("name", CATS)
def test_each_category_has_two_to_four_tasks(name):
    tasks = tasks_for(name)
    assert 2 <= len(tasks) <= 4
    assert len({t.name for t in tasks}) == len(tasks)


@pytest.mark.parametrize("task", TASK_PARAMS)
def test_task_parts_exist_and_texts_are_enough(task):
    spec = CATEGORIES[task.category]
    assert task.parts and set(task.parts) <= set(spec.parts)
    assert len({normalize_text(x) for x in task.texts}) >= MIN_TEXTS
    assert task.approach in (None, "+x", "-x", "+y", "-y", "+z", "-z")


@pytest.mark.parametrize("task", TASK_PARAMS)
def test_find_task_round_trips_every_text(task):
    for text in task.texts:
        assert find_task(text) is task
        assert find_task(text, category=task.category) is task
        assert find_task(f"  {text.upper()}.  ".replace(" ", "   ")) is task


def test_find_task_by_name_and_key():
    mug = find_task("hold_handle", category="mug")
    assert mug.category == "mug" and mug.parts == ("handle",)
    assert find_task("mug/hold_handle") is mug
    assert find_task("Hold Handle", category="Mug") is mug


def test_ambiguous_name_needs_a_category():
    with pytest.raises(UnknownTaskError, match="several tasks: .*mug/hold_handle.*cup/hold_handle"):
        find_task("hold_handle")


def test_unknown_task_lists_the_categorys_tasks():
    with pytest.raises(UnknownTaskError, match=r"'juggle the mug'.*hold_handle.*wrap_body.*pinch_rim"):
        find_task("juggle the mug", category="mug")
    with pytest.raises(UnknownTaskError, match="no task matches"):
        find_task("juggle the mug")


def test_unknown_category_in_task_lookups():
    with pytest.raises(UnknownCategoryError, match="known categories"):
        tasks_for("spoon")
    with pytest.raises(UnknownCategoryError):
        find_task("hold it", category="spoon")


def _replace(task: Task, **changes) -> tuple[Task, ...]:
    return tuple(dataclasses.replace(t, **changes) if t is task else t for t in TASKS)


def test_validation_catches_a_missing_part():
    bad = _replace(TASKS[0], parts=("body", "propeller"))
    with pytest.raises(TaskDefinitionError, match="propeller"):
        validate_tasks(bad)


def test_validation_catches_too_few_texts_and_shared_texts():
    few = _replace(TASKS[0], texts=TASKS[0].texts[:2])
    with pytest.raises(TaskDefinitionError, match="need at least"):
        validate_tasks(few)
    shared = _replace(TASKS[1], texts=TASKS[1].texts + (TASKS[0].texts[0],))
    with pytest.raises(TaskDefinitionError, match="also a text of"):
        validate_tasks(shared)


def test_validation_catches_task_counts_and_bad_approach():
    extra = TASKS + tuple(dataclasses.replace(TASKS[0], name=f"x{i}", texts=tuple(f"{i} {x}" for x in TASKS[0].texts))
                          for i in range(3))
    with pytest.raises(TaskDefinitionError, match="binoculars: 6 tasks"):
        validate_tasks(extra)
    with pytest.raises(TaskDefinitionError, match="approach"):
        validate_tasks(_replace(TASKS[0], approach="up"))


def test_tasks_on_optional_parts_apply_only_where_present():
    click = find_task("click", category="pen")
    pens = [generate("pen", seed) for seed in range(6)]
    with_button = [p for p in pens if "button" in p.present_parts()]
    without = [p for p in pens if "button" not in p.present_parts()]
    assert with_button and without
    assert all(click.applies_to(p.present_parts()) for p in with_button)
    assert not any(click.applies_to(p.present_parts()) for p in without)
