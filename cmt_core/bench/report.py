"""The benchmark report: ``OUT/report.md`` with the paper's tables, PNG plots and the run's
provenance (command, versions, machine, seeds), plus ``OUT/tables.json`` (every figure).

Tables (per hand of ``--hands``):

1. task-agnostic quality on novel instances of seen categories (paper Table 1);
2. task-oriented generalisation, seen and unseen categories, with the contact error
   against the dataset's ground-truth grasps (paper Table 2);
3. ablations on novel instances of seen categories (paper Table 3);

then cross-embodiment (ShadowHand templates → other hands) and real YCB objects.
"""

from __future__ import annotations

import json
import shlex
from pathlib import Path
from typing import Sequence

from ..io import atomic_write_json, atomic_write_text
from . import tables as T
from .environment import environment
from .methods import ABLATIONS, LABELS, METHODS, train_command
from .profiles import TEMPLATE_HAND

NOT_TRAINED = "not trained"


def _is(**kw):
    def pred(r):
        c = r["cell"]
        return all((c.get(k) in v) if isinstance(v, (set, tuple, list)) else c.get(k) == v for k, v in kw.items())

    return pred


def build_tables(profile, opts, records: Sequence[dict]) -> list[tuple[str, T.Table]]:
    """(section id, table) pairs, in report order."""
    rs, seed = profile.bootstrap, profile.seed
    out: list[tuple[str, T.Table]] = []
    seen_ablation_objects = {r["cell"]["object"] for r in records if r["cell"]["table"] == "ablation"}
    for hand in opts.hands:
        main = dict(table="main", hand=hand, template_hand=hand)
        rows = [(LABELS[m], _is(**main, method=m, split="seen")) for m in METHODS]
        out.append((f"table1_{hand}", T.build_table(
            f"Table 1 ({hand}): task-agnostic quality, seen categories, novel instances", rows, records, T.TABLE1_COLUMNS,
            resamples=rs, seed=seed)))
        for split in ("seen", "unseen"):
            rows = [(LABELS[m], _is(**main, method=m, split=split)) for m in METHODS]
            out.append((f"table2_{split}_{hand}", T.build_table(
                f"Table 2 ({hand}): task-oriented grasping, {split} categories", rows, records, T.TABLE2_COLUMNS,
                resamples=rs, seed=seed)))
        rows = []
        for a in ABLATIONS:
            ck = opts.ablation_checkpoint(a.name)
            if a.needs_training and ck is None:
                rows.append((a.label, f"{NOT_TRAINED}: `{train_command(a)}`"))
            else:
                rows.append((a.label, _is(table="ablation", ablation=a.name, hand=hand, template_hand=hand)))
        objs = seen_ablation_objects
        rows.append(("Ours", lambda r, objs=objs, hand=hand: _is(**main, method="ours", split="seen")(r)
                     and r["cell"]["object"] in objs))
        out.append((f"table3_{hand}", T.build_table(
            f"Table 3 ({hand}): ablations, seen categories, novel instances", rows, records, T.TABLE3_COLUMNS,
            resamples=rs, seed=seed)))
    cross = sorted({r["cell"]["hand"] for r in records if r["cell"]["table"] == "cross"})
    rows = []
    for h in cross:
        for m in ("nn_transfer", "ours_contact", "ours"):
            rows.append((f"{TEMPLATE_HAND} → {h}: {LABELS[m]}", _is(table="cross", hand=h, method=m)))
        if h in opts.hands:
            rows.append((f"{h} → {h}: Ours (own templates)", _is(table="main", hand=h, template_hand=h, method="ours", split="seen")))
    out.append(("cross", T.build_table(
        f"Cross-embodiment: {TEMPLATE_HAND} templates → other hands (seen categories, novel instances; contact error "
        f"against the {TEMPLATE_HAND} ground truth: the maps are object-centric)", rows, records, T.TABLE2_COLUMNS,
        resamples=rs, seed=seed, note="" if rows else "no cross-embodiment cells (no --hands with ShadowHand, or "
        "the profile has no cross hands)")))
    for hand in opts.hands:
        rows = [(LABELS[m], _is(table="real", hand=hand, method=m)) for m in METHODS]
        objs = sorted({r["cell"]["object"] for r in records if r["cell"]["table"] == "real" and r["cell"]["hand"] == hand})
        note = (f"objects: {', '.join(objs)}" if objs else
                "no real objects: no YCB scans were named (--reference DIR or $CMT_REFERENCE_DIR, --ycb DIR or "
                "$CMT_YCB) or found there, or the profile covers none "
                "of its categories (mug, bowl, cup, bottle, hammer, knife, screwdriver, power drill)")
        out.append((f"real_{hand}", T.build_table(f"Real objects ({hand}): YCB scans, task-free metrics", rows, records,
                                                  T.REAL_COLUMNS, resamples=rs, seed=seed, note=note)))
    return out


def plot_table(table: T.Table, path: Path, key: str = "lift_success", title: str = "SR lift (%)") -> Path | None:
    """Bar chart of one column with its interval as error bars; None without matplotlib or data."""
    labels, vals, lo, hi = [], [], [], []
    for f in table.figures:
        fig = f.get(key)
        if not fig:
            continue
        labels.append(f["label"])
        vals.append(fig["value"])
        lo.append(fig["value"] - fig["low"])
        hi.append(fig["high"] - fig["value"])
    if not vals:
        return None
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    fig, ax = plt.subplots(figsize=(max(4.0, 1.1 * len(vals) + 1.5), 3.2))
    ax.bar(range(len(vals)), vals, yerr=[lo, hi], capsize=4, color="#4c72b0")
    ax.set_xticks(range(len(vals)))
    ax.set_xticklabels(labels, rotation=25, ha="right", fontsize=8)
    ax.set_ylabel(title)
    ax.set_title(table.title, fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_report(out: Path, profile, opts, records: Sequence[dict], cells, *, simulator_note=None, simulator_name=None) -> dict:
    out = Path(out)
    env = environment()
    tables = build_tables(profile, opts, records)
    planned = len(cells)
    done = len(records)
    runs = []
    for p in sorted((out / "runs").glob("*.json")):
        try:
            runs.append(json.loads(p.read_text()))
        except (OSError, ValueError):
            pass
    sim = simulator_name or (records[0]["simulator"] if records else opts.simulator or "default")
    compute = sum(r.get("wall_seconds", 0.0) for r in records)
    lines = [
        "# cmt benchmark report",
        "",
        f"Profile **{profile.name}**, hands {', '.join(opts.hands)}; {done}/{planned} cells recorded"
        + ("" if done == planned else " (incomplete: rerun the same command, or run the missing shards, then `--merge`)") + ".",
        "",
        "## Provenance",
        "",
        f"- command: `{opts.command or 'cmt bench'}`",
        f"- merge (rebuild this report from the records): `cmt bench --out {shlex.quote(str(out))} --profile {profile.name} "
        f"--hands {' '.join(opts.hands)} --data {shlex.quote(str(opts.data))} --merge`",
        "- versions: " + ", ".join(f"{k} {env[k]}" for k in ("cmt", "python", "torch", "numpy", "sapien", "trimesh", "scipy")),
        f"- machine: {env['platform']}, {env['machine']}, processor {env['processor']}, {env['cpu_count']} CPUs"
        + (f" ({env['cpu_affinity']} usable)" if "cpu_affinity" in env else "")
        + f", torch threads {env['torch_threads']}, OMP_NUM_THREADS={env['omp_num_threads']}, GPU {env['cuda'] or 'none'}",
        f"- seeds: root seed {profile.seed}; each cell's seed is SHA-256 of (root seed, cell key), recorded in its "
        f"record; bootstrap seed {profile.seed}, {profile.bootstrap} resamples",
        f"- simulator: {sim}" + (f" ({simulator_note})" if simulator_note else "")
        + f"; protocols {', '.join(profile.protocols)}; lift trials per grasp {profile.lift_trials} (paper: 10)",
        f"- checkpoint: {opts.checkpoint or 'the shipped model ($CMT_CHECKPOINT or cmt_core/assets/model)'}; ablations: "
        f"{opts.ablations or 'none given (--ablations DIR)'}",
        f"- data: {opts.data} (ground truth: analytical template grasps on instance 0, carried and refined onto novel "
        f"instances from seed {profile.first_target_seed}; data simulator geometry)",
        f"- sizes: {len(profile.seen)} seen + {len(profile.unseen)} unseen categories, {profile.tasks} task(s), "
        f"{profile.targets} target(s) each, {profile.grasps} grasps per cell; budget {profile.budget_s / 60:.0f} min",
        f"- selection: every method returns the best of {profile.transfer.candidates_per_grasp} candidates per grasp "
        f"({profile.transfer.samples_per_grasp} map samples x {profile.transfer.recovery_restarts} restarts for the "
        f"model; {profile.transfer.candidates_per_grasp} restarts of the one copied map for NN transfer; "
        f"{profile.transfer.candidates_per_grasp} optimisations per grasp for analytical synthesis), ranked by one "
        "rule: within the penetration gate (4 mm) first, then the method's own energy; no simulator selects",
        f"- time: {compute / 60:.1f} min of cell compute in the records; runs: "
        + ("; ".join(f"shard {r['shard']}: ran {r['ran']} of its {r['cells']} cells in {r['wall_seconds'] / 60:.1f} min" for r in runs) or "none"),
        "",
        "Figures: mean [95 % interval] (Wilson for success rates, bootstrap over grasps for means); "
        "SR lift = paper's SR (majority of lift trials held), SR six-dir = all six gravity directions held; "
        "Pen. = deepest object point inside the hand (mm); Cov. = hand points within ±2 mm of the surface; "
        "Cont. err. = RMS distance of the grasp's contact map to the nearest ground-truth grasp's (0-1 scale); "
        "s / grasp = method wall time per grasp, simulation excluded.",
        "",
    ]
    figs_json = []
    for sid, table in tables:
        lines += [f"## {table.title}", ""]
        if table.note:
            lines += [table.note, ""]
        lines += [table.markdown(), ""]
        lines += [f"Command: `{opts.command or 'cmt bench'}`"]
        if sid.startswith("table3"):
            lines += ["", "Ablation checkpoints are read from `--ablations DIR/<name>/`; each is trained on the shipped "
                          "model's data by the command in its row (config files in `configs/`)."]
        png = plot_table(table, out / "figures" / f"{sid}.png")
        if png is not None:
            lines += ["", f"![{table.title}](figures/{png.name})"]
        lines.append("")
        figs_json.append({"id": sid, "title": table.title, "rows": table.figures})
    bad = [r for r in records if r.get("status") != "ok"]
    if bad:
        lines += ["## Failed and skipped cells", ""]
        for r in bad[:30]:
            lines.append(f"- `{r['key']}`: {r['status']}: {r.get('reason', '')}")
        if len(bad) > 30:
            lines.append(f"- ... and {len(bad) - 30} more (see records/)")
        lines.append("")
    path = out / "report.md"
    atomic_write_text(path, "\n".join(lines))
    atomic_write_json(out / "tables.json", {"profile": profile.name, "environment": env, "tables": figs_json})
    return {"path": path, "complete": done == planned, "tables": figs_json}
