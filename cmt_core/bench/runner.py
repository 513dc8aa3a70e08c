"""The benchmark loop: plan the cells, build or find the data, run each cell once, merge.

The cells (:mod:`cmt_core.bench.plan`) are run one by one (:mod:`cmt_core.bench.cells`),
each written as one record ``OUT/records/<key>.json`` (atomically). A rerun skips cells
whose record exists (resume); ``--shard K/N`` takes the K-th of N contiguous blocks of the
fixed plan; :func:`merge` builds the report from whatever records exist, from any number of
shards.

Layout under ``OUT``::

    settings.json          profile, hands, checkpoint, ablations (a rerun must match)
    data/<hand>/           ground-truth dataset per hand (:mod:`cmt_core.bench.data`, resumable)
    records/<key>.json     one per cell
    runs/<shard>-<n>.json  wall time and cells run by each run of each shard
    report.md, figures/*.png, tables.json
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path
from typing import Callable, Sequence

import torch

from ..errors import CmtError
from ..io import atomic_write_json, parse_shard
from .cells import RECORD_FORMAT, BenchContext, run_cell
from .data import REFERENCE_ENV, YCB_ENV, BenchData, ycb_root
from .methods import ABLATIONS
from .plan import BenchOptions, Cell, plan_cells, shard_cells
from .profiles import BenchProfile

__all__ = (
    "BenchData", "BenchOptions", "Cell", "REFERENCE_ENV", "YCB_ENV", "load_records", "merge", "parse_shard",
    "plan_cells", "record_path", "run_bench", "settings_doc", "shard_cells", "ycb_root",
)


def record_path(out: Path, cell: Cell) -> Path:
    return out / "records" / f"{cell.key}.json"


def load_records(out: Path) -> list[dict]:
    recs = []
    for p in sorted((out / "records").glob("*.json")):
        try:
            r = json.loads(p.read_text())
        except (OSError, ValueError):
            continue  # a damaged record is redone by the next run
        if r.get("format") == RECORD_FORMAT:
            recs.append(r)
    return recs


def _record_ok(path: Path) -> bool:
    try:
        return json.loads(path.read_text()).get("format") == RECORD_FORMAT
    except (OSError, ValueError):
        return False


def settings_doc(profile: BenchProfile, opts: BenchOptions) -> dict:
    ablations = {}
    for a in ABLATIONS:
        ck = opts.ablation_checkpoint(a.name)
        ablations[a.name] = {"label": a.label, "needs_training": a.needs_training, "checkpoint": None if ck is None else str(ck)}
    return {"format": "cmt-bench/1", "profile": profile.describe(), "hands": list(opts.hands), "data": str(opts.data),
            "checkpoint": opts.checkpoint, "ablations_dir": None if opts.ablations is None else str(opts.ablations),
            "ablations": ablations, "simulator": opts.simulator}


def _check_settings(out: Path, doc: dict) -> None:
    path = out / "settings.json"
    mine = json.loads(json.dumps(doc))
    if path.is_file():
        theirs = json.loads(path.read_text())
        same = {k: theirs.get(k) for k in ("profile", "hands", "data", "simulator")} == {k: mine.get(k) for k in ("profile", "hands", "data", "simulator")}
        if not same:
            raise CmtError(f"{out} holds a benchmark with other settings ({path}); use a new --out, the same "
                           "--profile/--hands/--data/--simulator, or delete the folder")
    atomic_write_json(path, mine, sort_keys=True)  # ablations may have appeared


def run_bench(profile: BenchProfile, opts: BenchOptions, *, shard: tuple[int, int] | None = None, registry=None,
              limit: int | None = None, on_record: Callable[[dict], None] | None = None) -> dict:
    """Run this shard's cells that have no record yet, then merge every record into the report.

    Returns ``{"planned", "mine", "ran", "skipped_existing", "report", "wall_seconds", ...}``."""
    from ..plugins import build_registry

    t_start = time.perf_counter()
    registry = registry if registry is not None else build_registry()
    for h in opts.hands:
        registry.hand_spec(h)  # UnknownHandError names the registered hands
    out = Path(opts.out)
    out.mkdir(parents=True, exist_ok=True)
    _check_settings(out, settings_doc(profile, opts))
    torch.manual_seed(profile.seed)
    data = BenchData(opts.data, profile, registry, progress=opts.progress)
    cells = plan_cells(profile, opts, data)
    ycb = opts.ycb_root()
    if profile.real_objects > 0 and ycb is None:
        print(f"cmt bench: no reference data named (--reference DIR or ${REFERENCE_ENV}, or --ycb DIR or ${YCB_ENV}): "
              "the real-object tables stay empty", file=sys.stderr)
    elif profile.real_objects > 0 and not ycb.is_dir():
        print(f"cmt bench: no YCB scans at {ycb} (from --ycb/--reference, ${YCB_ENV} or ${REFERENCE_ENV}): "
              "the real-object tables stay empty", file=sys.stderr)
    mine = shard_cells(cells, shard)
    todo = [c for c in mine if not _record_ok(record_path(out, c))]
    ctx = BenchContext(profile, opts, registry)
    bar = None
    if opts.progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(mine), initial=len(mine) - len(todo), desc="cmt bench", unit="cell", file=sys.stderr)
    ran = 0
    try:
        for cell in todo:
            if limit is not None and ran >= limit:
                break
            if bar is not None:
                bar.set_postfix_str(f"{cell.ablation or cell.method} {cell.hand} {cell.object}")
            rec = run_cell(ctx, data, cell)
            atomic_write_json(record_path(out, cell), rec)
            ran += 1
            if on_record is not None:
                on_record(rec)
            if bar is not None:
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    wall = time.perf_counter() - t_start
    tag = "all" if shard is None else f"{shard[0]}of{shard[1]}"
    run_doc = {"shard": tag, "cells": len(mine), "ran": ran, "wall_seconds": round(wall, 2), "command": opts.command,
               "finished": time.strftime("%Y-%m-%d %H:%M:%S")}
    n = len(list((out / "runs").glob(f"{tag}-*.json"))) if (out / "runs").is_dir() else 0
    atomic_write_json(out / "runs" / f"{tag}-{n:03d}.json", run_doc)  # one per run
    report = merge(out, profile, opts, cells=cells, simulator_note=ctx.simulator_note, simulator_name=ctx.simulator_name)
    return {"planned": len(cells), "mine": len(mine), "ran": ran, "skipped_existing": len(mine) - len(todo) if limit is None else None,
            "wall_seconds": round(wall, 2), "report": str(report["path"]), "complete": report["complete"],
            "tables": report["tables"]}


def merge(out: Path, profile: BenchProfile, opts: BenchOptions, *, cells: Sequence[Cell] | None = None, registry=None,
          simulator_note: str | None = None, simulator_name: str | None = None) -> dict:
    """Build ``OUT/report.md`` (and figures, ``tables.json``) from every record under ``OUT``."""
    from .report import write_report

    out = Path(out)
    if cells is None:
        from ..plugins import build_registry

        registry = registry if registry is not None else build_registry()
        cells = plan_cells(profile, opts, BenchData(opts.data, profile, registry))
    records = load_records(out)
    planned = {c.key for c in cells}
    records = [r for r in records if r["key"] in planned]
    return write_report(out, profile, opts, records, cells, simulator_note=simulator_note, simulator_name=simulator_name)
