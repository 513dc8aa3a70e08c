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


# ----------------------------------------------------------------------------- the shipped table file
def test_the_task_table_ships_as_a_data_file_and_reads_back_the_same(tmp_path):
    import json
    from importlib import resources

    from cmt_core.data.tasks import TABLE_FORMAT, TASK_TABLE, load_task_table

    doc = json.loads(resources.files("cmt_core.data").joinpath(TASK_TABLE).read_text(encoding="utf-8"))
    assert doc["format"] == TABLE_FORMAT
    copy = tmp_path / "tasks.json"
    copy.write_text(json.dumps(doc))
    assert load_task_table(copy) == TASKS


@pytest.mark.parametrize("change, message", [
    (lambda d: d.update(format="other"), "not a task table"),
    (lambda d: d.update(categories=[]), "must map each category"),
    (lambda d: d["categories"]["mug"][0].pop("texts"), r"mug\[0\]: a task has exactly the keys"),
    (lambda d: d["categories"]["mug"][0].update(parts="handle"), r"mug\[0\]: 'parts' must be a non-empty list"),
    (lambda d: d["categories"]["mug"][0].update(approach="up"), "approach 'up'"),
    (lambda d: d["categories"]["mug"][0].update(name="Hold Handle"), "must be snake_case"),
], ids=["format", "categories", "keys", "parts", "approach", "name"])
def test_a_malformed_task_table_is_refused_naming_the_entry(tmp_path, change, message):
    import json

    from cmt_core.data.tasks import TABLE_FORMAT, load_task_table

    doc = {"format": TABLE_FORMAT, "categories": {"mug": [
        {"name": "hold_handle", "parts": ["handle"], "approach": None, "texts": ["hold the mug by its handle"]}]}}
    change(doc)
    path = tmp_path / "tasks.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(TaskDefinitionError, match=message):
        load_task_table(path)
    path.write_text("{not json")
    with pytest.raises(TaskDefinitionError, match="not valid JSON"):
        load_task_table(path)
