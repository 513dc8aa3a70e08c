"""The README's benchmark table, produced from a committed ``cmt bench`` run rather than typed.

Reads ``benchmarks/results/<profile>/tables.json`` (written by ``cmt bench``) and rewrites the
README's block between ``<!-- readme_bench -->`` and ``<!-- /readme_bench -->``: for each hand,
SAPIEN lift success with its 95 % interval, penetration, coverage and wall seconds per returned
grasp of every compared method on novel instances of seen categories, plus the paper's
recovery as an ablation row. ``tests/test_readme.py`` checks that the README quotes the file::

    python scripts/readme_bench.py                  # from benchmarks/results/cpu/tables.json
    python scripts/readme_bench.py --results benchmarks/results/quick
    python scripts/readme_bench.py --check          # only compare the README with the file
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DEFAULT_RESULTS = ROOT / "benchmarks" / "results" / "cpu"
BEGIN, END = "<!-- readme_bench -->", "<!-- /readme_bench -->"
HANDS = {"shadowhand": "ShadowHand", "inspire": "Inspire", "mano": "MANO"}
#: (row label in the benchmark's tables, name in the README)
METHODS = (
    ("Analytical (cmt synthesis)", "analytical (cmt synthesis)"),
    ("NN transfer (Tink-like)", "nearest-neighbour transfer"),
    ("Ours-Contact", "Ours-Contact"),
    ("Ours", "Ours"),
)
PAPER_RECOVERY = "paper's recovery"  #: prefix of the ablation row with the paper's energy and search


def _rows(doc: dict, table_id: str) -> dict[str, dict]:
    for table in doc["tables"]:
        if table["id"] == table_id:
            return {row["label"]: row for row in table["rows"]}
    return {}


def _cell(row: dict | None, timing: bool = True) -> str:
    """``SR % [low, high] / pen. mm / coverage % / s per grasp`` of one row ('—' when missing)."""
    if not row or not row.get("lift_success"):
        return "—"
    sr = row["lift_success"]
    parts = [f"{sr['value']:.0f} [{sr['low']:.0f}, {sr['high']:.0f}]",
             f"{row['penetration_mm']['value']:.2f}", f"{row['coverage']['value']:.1f}"]
    if timing and row.get("seconds_per_grasp"):
        parts.append(f"{row['seconds_per_grasp']['value']:.1f}")
    return " / ".join(parts)


def _grasps_text(grasps: dict[str, int]) -> str:
    counts = set(grasps.values())
    if len(counts) == 1:
        return f"{counts.pop()} grasps a row"
    return ", ".join(f"{HANDS[h]} {n} grasps a row" for h, n in grasps.items())


def render(doc: dict, results: Path) -> str:
    """The README block for the benchmark tables in ``doc`` (a ``tables.json``)."""
    hands = [h for h in HANDS if _rows(doc, f"table1_{h}")]
    grasps = {h: max((r.get("lift_success") or {}).get("n", 0) for r in _rows(doc, f"table1_{h}").values())
              for h in hands}
    rel = results.resolve().relative_to(ROOT) if results.resolve().is_relative_to(ROOT) else results
    settings = results / "settings.json"
    trials = json.loads(settings.read_text())["profile"].get("lift_trials") if settings.is_file() else None
    lift = f"SAPIEN lift ({trials} trials)" if trials else "SAPIEN lift"
    lines = [BEGIN,
             f"`{doc['profile']}` profile, novel instances of seen categories, {lift}; every method the best of the "
             "same number of candidates per returned grasp by one rule (within the penetration gate, then its own energy). "
             "SR lift % [95 % interval] / pen. mm / coverage % / wall s per returned grasp on the run's shared "
             f"machine, simulation excluded; {_grasps_text(grasps)} (all tables and the budget: `{rel}/report.md`):", "",
             "| method | " + " | ".join(HANDS[h] for h in hands) + " |",
             "|---|" + "---|" * len(hands)]
    for label, name in METHODS:
        lines.append(f"| {name} | " + " | ".join(_cell(_rows(doc, f"table1_{h}").get(label)) for h in hands) + " |")
    ablation = []
    for h in hands:
        rows = _rows(doc, f"table3_{h}")
        ablation.append(next((r for lab, r in rows.items() if lab.startswith(PAPER_RECOVERY)), None))
    if any(ablation):
        lines.append("| paper's recovery (ablation; no timing) | "
                     + " | ".join(_cell(r, timing=False) for r in ablation) + " |")
    lines.append(END)
    return "\n".join(lines)


def readme_block(text: str) -> str | None:
    m = re.search(re.escape(BEGIN) + r".*?" + re.escape(END), text, flags=re.S)
    return m.group(0) if m else None


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--results", type=Path, default=DEFAULT_RESULTS,
                    help="a cmt bench output folder holding tables.json (default benchmarks/results/cpu)")
    ap.add_argument("--check", action="store_true", help="only check that the README quotes the results")
    args = ap.parse_args(argv)
    tables = args.results / "tables.json"
    if not tables.is_file():
        raise SystemExit(f"no {tables}: run cmt bench --out {args.results} first")
    doc = json.loads(tables.read_text())
    block = render(doc, args.results)
    text = README.read_text()
    old = readme_block(text)
    if old is None:
        raise SystemExit(f"README.md has no {BEGIN} ... {END} block to fill")
    if args.check:
        if old != block:
            print(f"README.md does not quote {tables}; run python scripts/readme_bench.py", file=sys.stderr)
            return 1
        return 0
    README.write_text(text.replace(old, block))
    print(f"rewrote the README's benchmark block from {tables}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
