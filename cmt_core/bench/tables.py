"""Aggregation of benchmark records into the paper's tables, with confidence intervals.

Success rates get Wilson score intervals (exact enough at the small n of a quick run, never
outside [0, 1], non-degenerate at 0/n and n/n); means (penetration, coverage, contact
error, seconds) get percentile bootstrap intervals over grasps (seeded, so a report is
reproducible). Grasps on one object are not independent, so with few objects the intervals
are optimistic; the tables print the number of objects beside the number of grasps.

Units in the tables: SR and coverage in %, penetration in mm, contact error on the 0-1
scale (per-point RMS, :func:`cmt_core.metrics.contact_error`), seconds per grasp.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Iterable, Sequence

import numpy as np

from ..intervals import Z95, wilson_interval  # noqa: F401  (part of this module's interface)


def bootstrap_mean_interval(values: Sequence[float], *, resamples: int = 1000, seed: int = 0,
                            level: float = 0.95) -> tuple[float, float, float] | None:
    """(mean, low, high): percentile bootstrap interval of the mean of finite ``values``;
    None when there are none. One value gives a zero-width interval."""
    x = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=np.float64)
    if x.size == 0:
        return None
    mean = float(x.mean())
    if x.size == 1:
        return mean, mean, mean
    rng = np.random.default_rng(seed)
    means = x[rng.integers(0, x.size, size=(resamples, x.size))].mean(1)
    a = (1 - level) / 2
    lo, hi = np.quantile(means, [a, 1 - a])
    return mean, float(lo), float(hi)


@dataclass(frozen=True)
class Column:
    """One table column: a per-grasp key, how it is summarised, and how it is printed."""

    key: str  #: field of a grasp row
    title: str
    kind: str = "mean"  #: "rate" (bools, Wilson) or "mean" (bootstrap)
    scale: float = 1.0  #: multiply before printing (1 → %: 100)
    digits: int = 1


SR_LIFT = Column("lift_success", "SR lift (%)", "rate", 100.0, 1)
SR_SIX = Column("six_directions_success", "SR six-dir (%)", "rate", 100.0, 1)
PEN = Column("penetration_mm", "Pen. (mm)", "mean", 1.0, 2)
COV = Column("coverage", "Cov. (%)", "mean", 100.0, 1)
CONT = Column("contact_error", "Cont. err.", "mean", 1.0, 4)
SECS = Column("seconds_per_grasp", "s / grasp", "mean", 1.0, 2)

TABLE1_COLUMNS = (SR_LIFT, SR_SIX, PEN, COV, SECS)
TABLE2_COLUMNS = (SR_LIFT, SR_SIX, PEN, COV, CONT)
TABLE3_COLUMNS = (SR_LIFT, PEN, COV, CONT)
REAL_COLUMNS = (SR_LIFT, SR_SIX, PEN, COV, SECS)


def grasp_rows(records: Iterable[dict]) -> list[dict]:
    """Per-grasp rows of the ``ok`` records, each with the record's seconds per grasp."""
    out = []
    for r in records:
        if r.get("status") != "ok":
            continue
        for g in r.get("grasps", []):
            out.append(dict(g, seconds_per_grasp=r.get("seconds_per_grasp"), object=r["cell"]["object"]))
    return out


def summarise(records: Sequence[dict], columns: Sequence[Column], *, resamples: int = 1000, seed: int = 0) -> dict:
    """Figures of one table row: per column ``{value, low, high, n}`` (printed units), and
    the counts of grasps, objects and records by status."""
    rows = grasp_rows(records)
    out: dict = {"grasps": len(rows), "objects": len({r["object"] for r in rows}),
                 "records": len(records), "failed": sum(r.get("status") == "failed" for r in records),
                 "skipped": sum(r.get("status") == "skipped" for r in records)}
    for c in columns:
        vals = [r.get(c.key) for r in rows]
        if c.kind == "rate":
            v = [bool(x) for x in vals if x is not None]
            if not v:
                out[c.key] = None
                continue
            k = sum(v)
            lo, hi = wilson_interval(k, len(v))
            out[c.key] = {"value": c.scale * k / len(v), "low": c.scale * lo, "high": c.scale * hi, "n": len(v)}
        else:
            got = bootstrap_mean_interval([x for x in vals if x is not None], resamples=resamples, seed=seed)
            if got is None:
                out[c.key] = None
                continue
            m, lo, hi = got
            n = sum(1 for x in vals if x is not None and math.isfinite(x))
            out[c.key] = {"value": c.scale * m, "low": c.scale * lo, "high": c.scale * hi, "n": n}
    return out


def fmt_cell(fig: dict | None, digits: int) -> str:
    """``"84.6 [70.1, 93.0]"``, or "–" when the column has no data."""
    if fig is None:
        return "–"
    v, lo, hi = fig["value"], fig["low"], fig["high"]
    if lo == hi:
        return f"{v:.{digits}f}"
    return f"{v:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


@dataclass
class Table:
    """A rendered table: a title, the column titles and rows of strings, and the raw figures."""

    title: str
    headers: list[str]
    rows: list[list[str]]
    figures: list[dict]  #: per row: label + :func:`summarise` output (or a note)
    note: str = ""

    def markdown(self) -> str:
        lines = [f"| {' | '.join(self.headers)} |", f"|{'|'.join('---' for _ in self.headers)}|"]
        lines += [f"| {' | '.join(r)} |" for r in self.rows]
        return "\n".join(lines)


def build_table(title: str, row_specs: Sequence[tuple[str, Callable[[dict], bool] | str]], records: Sequence[dict],
                columns: Sequence[Column], *, resamples: int = 1000, seed: int = 0, note: str = "") -> Table:
    """Rows from ``(label, predicate over records | fixed note string)``; a string row is
    printed as is across the columns (e.g. "not trained: <command>")."""
    headers = ["Method", *[c.title for c in columns], "grasps (objects)"]
    rows, figs = [], []
    for label, spec in row_specs:
        if isinstance(spec, str):
            rows.append([label, spec, *["" for _ in columns[1:]], ""])
            figs.append({"label": label, "note": spec})
            continue
        sel = [r for r in records if spec(r)]
        s = summarise(sel, columns, resamples=resamples, seed=seed)
        cells = [fmt_cell(s[c.key], c.digits) for c in columns]
        extra = f"{s['grasps']} ({s['objects']})"
        if s["failed"] or s["skipped"]:
            extra += f"; {s['failed']} failed, {s['skipped']} skipped"
        rows.append([label, *cells, extra])
        figs.append(dict(s, label=label))
    return Table(title, headers, rows, figs, note)
