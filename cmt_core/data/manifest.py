"""The manifest of a dataset folder: ``manifest.json``, rebuilt from the item records alone.

It is derived, never edited: every run rebuilds it from ``items/*.json`` (sorted, no
timestamps), so a folder filled by several shards or resumed runs gets the same manifest as
one uninterrupted run. It holds the settings, which planned items are missing, counts (items,
objects, grasps, pairs by source, category, task and hand), the synthesis yield and every
item record.
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterable

from ..io import atomic_write_json
from ..synthesis.errors import DatasetError
from .layout import FORMAT, json_ok


def build_manifest(out: str | Path, expected: Iterable[str] | None = None) -> dict:
    """The manifest of a folder, from its item records alone (deterministic)."""
    out = Path(out)
    settings = json_ok(out / "dataset.json")
    if settings is None:
        raise DatasetError(f"{out} is not a dataset folder (no readable dataset.json); build it with `cmt data build`")
    records = []
    for p in sorted((out / "items").glob("*.json")):
        rec = json_ok(p)
        if rec is None:
            raise DatasetError(f"{p} is not valid JSON; delete it and rerun `cmt data build` to redo that item")
        records.append(rec)
    records.sort(key=lambda r: r["id"])
    ids = [r["id"] for r in records]
    expected = sorted(expected) if expected is not None else None
    per_cat: dict[str, int] = {}
    per_task: dict[str, int] = {}
    per_hand: dict[str, int] = {}
    sources: dict[str, int] = {}
    excluded = 0
    syn = {"template": [0, 0], "target": [0, 0]}
    objects = set()
    for r in records:
        n = len(r.get("pairs", []))
        per_cat[r["category"]] = per_cat.get(r["category"], 0) + n
        key = f"{r['category']}/{r['task']}"
        per_task[key] = per_task.get(key, 0) + n
        per_hand[r["hand"]] = per_hand.get(r["hand"], 0) + n
        for pr in r.get("pairs", []):
            sources[pr["source"]] = sources.get(pr["source"], 0) + 1
        excluded += len(r.get("excluded", []))
        if "template" in r:
            objects.add(f"{r['category']}/{r['template']['object']}")
            s = r["template"]["synthesis"]
            syn["template"][0] += s.get("attempted", 0)
            syn["template"][1] += s.get("accepted", 0)
        for t in r.get("targets", []):
            objects.add(f"{r['category']}/{t['object']}")
            if "synthesis" in t:
                syn["target"][0] += t["synthesis"].get("attempted", 0)
                syn["target"][1] += t["synthesis"].get("accepted", 0)
    manifest = {
        "format": FORMAT,
        "settings": settings,
        "pairs_dir": "pairs",
        "complete": None if expected is None else set(expected) <= set(ids),
        "missing": None if expected is None else [i for i in expected if i not in set(ids)],
        "counts": {
            "items": len(records),
            "objects": len(objects),
            "pairs": sum(per_cat.values()),
            "template_grasps": sum(r.get("template", {}).get("kept", 0) for r in records),
            "target_grasps": sum(t.get("kept", 0) for r in records for t in r.get("targets", [])),
            "pairs_by_source": dict(sorted(sources.items())),
            "target_grasps_not_paired": excluded,
            "pairs_per_category": dict(sorted(per_cat.items())),
            "pairs_per_task": dict(sorted(per_task.items())),
            "pairs_per_hand": dict(sorted(per_hand.items())),
            "skipped": sorted([r["id"] for r in records if "skipped" in r]),
        },
        "synthesis_yield": {
            k: {"attempted": a, "accepted": b, "yield": round(b / a, 4) if a else None} for k, (a, b) in syn.items()
        },
        "items": records,
    }
    return manifest


def write_manifest(out: str | Path, expected: Iterable[str] | None = None) -> dict:
    """Rebuild ``manifest.json`` from the item records (``expected``: the planned item ids)."""
    out = Path(out)
    manifest = build_manifest(out, expected)
    atomic_write_json(out / "manifest.json", manifest, sort_keys=True)
    return manifest


def summary_lines(manifest: dict) -> list[str]:
    """Human-readable summary of a manifest (what ``cmt data build`` prints)."""
    c = manifest["counts"]
    lines = [
        f"items {c['items']}  objects {c['objects']}  template grasps {c['template_grasps']}  "
        f"target grasps {c['target_grasps']}  pairs {c['pairs']} {c['pairs_by_source']}",
    ]
    for key in ("template", "target"):
        y = manifest["synthesis_yield"][key]
        lines.append(f"synthesis yield ({key}): {y['accepted']}/{y['attempted']} = {y['yield']}")
    lines.append("pairs per category: " + ", ".join(f"{k} {v}" for k, v in c["pairs_per_category"].items()))
    lines.append("pairs per task: " + ", ".join(f"{k} {v}" for k, v in c["pairs_per_task"].items()))
    lines.append("pairs per hand: " + ", ".join(f"{k} {v}" for k, v in c["pairs_per_hand"].items()))
    if c["skipped"]:
        lines.append("skipped items: " + ", ".join(c["skipped"]))
    if manifest.get("missing"):
        lines.append(f"not built yet ({len(manifest['missing'])}): " + ", ".join(manifest["missing"][:10]) +
                     (" ..." if len(manifest["missing"]) > 10 else ""))
    return lines
