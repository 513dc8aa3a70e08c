"""The shipped template grasps obey the template rule: they hold, the thumb touches, 3+ parts touch."""

from __future__ import annotations

import functools

import pytest

from cmt_core.grasp_file import load_grasp_file
from cmt_core.objects.cloud import ObjectCloud
from cmt_core.plugins import build_registry
from cmt_core.transfer.assets import DEMO_HANDS, TASK_SLUG, TEMPLATES_DIR, template_grasp_file
from cmt_core.transfer.template_rule import MIN_PARTS, MIN_TRIAL_RATE, template_verdicts

#: every shipped template grasp file, as (hand, task)
FILES = sorted(tuple(p.stem.split("_", 1)[1].rsplit("_", 1)[::-1]) for p in TEMPLATES_DIR.glob("mug_*.json"))


@functools.lru_cache(maxsize=None)
def template_cloud() -> ObjectCloud:
    return ObjectCloud.from_file(TEMPLATES_DIR / "template_mug.ply", 2048, seed=0)


def test_every_built_in_hand_ships_a_handle_template():
    for hand in DEMO_HANDS:
        assert template_grasp_file(hand, TASK_SLUG) is not None, f"no shipped {TASK_SLUG} template for {hand}"
    assert len(FILES) >= len(DEMO_HANDS)
    for hand, task in FILES:
        gs = load_grasp_file(template_grasp_file(hand, task))
        assert gs.hand == hand and gs.grasps, (hand, task)
        assert gs.object_mesh == "template_mug.ply"


@pytest.mark.parametrize("hand,task", FILES)
def test_shipped_template_touches_with_the_thumb_and_three_parts(hand, task):
    """The geometric half of the rule, recomputed from the file's poses."""
    registry = build_registry()
    model = registry.load_hand(hand)
    gs = load_grasp_file(template_grasp_file(hand, task))
    recorded = [g.metrics.get("template_rule", {}).get("trial_rate") for g in gs.grasps]
    assert all(r is not None and r >= MIN_TRIAL_RATE for r in recorded), f"recorded lift trial rates {recorded}"
    verdicts = template_verdicts(model, gs.poses(model), template_cloud(), trial_rates=recorded)
    for v in verdicts:
        assert v.thumb_contact, f"{hand} {task}: the thumb does not touch"
        assert v.contact_parts >= MIN_PARTS, f"{hand} {task}: {v.contact_parts} parts touch"
        assert v.ok


@pytest.mark.parametrize("hand,task", FILES)
def test_shipped_template_holds_in_sapien(hand, task):
    """The physical half of the rule: each grasp holds in 8 of 10 lift trials, simulated anew."""
    registry = build_registry()
    if "sapien" not in registry.simulator_names():
        pytest.skip("SAPIEN is not installed (pip install -e '.[sim]')")
    model = registry.load_hand(hand)
    gs = load_grasp_file(template_grasp_file(hand, task))
    sim = registry.load_simulator("sapien")
    verdicts = template_verdicts(model, gs.poses(model), template_cloud(), sim)
    rates = [v.trial_rate for v in verdicts]
    assert all(r >= MIN_TRIAL_RATE for r in rates), f"{hand} {task}: lift trial rates {rates}"
