"""The README's demo figures, produced rather than typed.

Runs ``cmt demo`` (16 grasps, the default simulator, the shipped model) for each built-in
hand and each of ``--seeds`` (default 0, 1, 2: one seed's 16 grasps vary more than their
interval says), the hands side by side, writes what it printed and measured to
``docs/readme_figures.json`` (the success rate pooled over the seeds), and rewrites the
README's demo block (between ``<!-- readme_figures:demo -->`` and
``<!-- /readme_figures:demo -->``) from it. ``tests/test_readme.py`` checks that the README
quotes exactly what the JSON holds. Rerun after anything that moves the demo's results (the
model, recovery, the simulator)::

    python scripts/readme_figures.py            # all hands at once, about ten minutes on 2 CPU cores; updates the README
    python scripts/readme_figures.py --check    # only compare the README with docs/readme_figures.json
"""

from __future__ import annotations

import argparse
import io
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from contextlib import redirect_stdout
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FIGURES = ROOT / "docs" / "readme_figures.json"
README = ROOT / "README.md"
HANDS = ("shadowhand", "inspire", "mano")
SHOWN = "inspire"  #: the hand whose demo output the README prints
NAMES = {"shadowhand": "ShadowHand", "inspire": "Inspire", "mano": "MANO"}
BEGIN, END = "<!-- readme_figures:demo -->", "<!-- /readme_figures:demo -->"


def start_demo(hand: str, work: Path, num: int, seed: int = 0):
    """Start ``cmt demo --hand HAND --num NUM --seed SEED --json`` in a fresh folder (under
    ``time`` where it exists, for the CPU seconds the run took)."""
    cmd = [sys.executable, "-m", "cmt_core.cli", "demo", "--hand", hand, "--num", str(num), "--seed", str(seed),
           "--out", str(work / hand), "--json", "--no-progress", "--no-pictures"]
    timer = shutil.which("time") or ("/usr/bin/time" if Path("/usr/bin/time").exists() else None)
    if timer:
        cmd = [timer, "-f", "%U %S", "-o", str(work / f"{hand}.cpu")] + cmd
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
                            env={**os.environ, "OMP_NUM_THREADS": "1"}), time.perf_counter()


def finish_demo(hand: str, work: Path, proc, t0: float) -> dict:
    """The summary of a started demo, with its wall time, CPU seconds and the load average."""
    out, err = proc.communicate()
    if proc.returncode != 0:
        raise SystemExit(f"cmt demo --hand {hand} failed:\n{err}")
    summary = json.loads(out)
    summary["command_wall_s"] = round(time.perf_counter() - t0, 1)
    summary["load_average"] = round(os.getloadavg()[0], 1)  # other work on the machine slows the run
    cpu = work / f"{hand}.cpu"
    if cpu.is_file():
        summary["cpu_s"] = round(sum(float(x) for x in cpu.read_text().split()[-2:]), 1)
    return summary


def console_lines(summary: dict) -> list[str]:
    """What ``cmt demo --hand HAND --out cmt_demo`` prints above its file lines."""
    from cmt_core.cli.transfer import print_summary
    from cmt_core.transfer.demo import DEMO_TASK

    buf = io.StringIO()
    with redirect_stdout(buf):
        print(f"cmt demo: {DEMO_TASK!r}, template {summary['template_hand']} grasp on the template mug "
              f"→ {summary['grasps']} {summary['hand']} grasps on a novel mug")
        print_summary({**summary, "files": {}})
    return [ln for ln in buf.getvalue().splitlines() if not ln.startswith("wrote ")]


def render(doc: dict) -> str:
    """The README's demo block from the figures."""
    shown = doc["console"]
    hands = doc["hands"]
    seeds = doc.get("seeds", [0])
    if len(seeds) > 1:
        srs = ", ".join(f"{NAMES.get(h, h)} {hands[h]['SR']} ({hands[h]['held']}/{hands[h]['grasps']})" for h in hands)
        runs = f"{doc['grasps']} grasps × seeds {', '.join(map(str, seeds))}"
    else:
        srs = ", ".join(f"{NAMES.get(h, h)} {hands[h]['SR']}" for h in hands)
        runs = f"{doc['grasps']} grasps"
    def runs_of(key):  # one figure per hand (older files) or one per run
        out = []
        for h in hands.values():
            v = h.get(key)
            out += [x for x in (v if isinstance(v, list) else [v]) if x is not None]
        return out

    cpus, walls = runs_of("cpu_s"), runs_of("wall_s")
    load = max(hands[h].get("load_average", 0.0) for h in hands)
    cost = (f"{min(cpus):.0f}–{max(cpus):.0f} CPU s a demo (one core each, simulation included)" if cpus else
            f"{min(walls):.0f}–{max(walls):.0f} s a demo on {doc['machine']} (load average up to {load:.1f} while "
            "measured)")
    return "\n".join([
        BEGIN,
        "```console",
        f"$ cmt demo --hand {shown['hand']} --num {doc['grasps']} --out cmt_demo",
        *shown["lines"],
        "```",
        "",
        f"SR with the shipped model ({runs}, {doc['simulator']} lift): {srs}; "
        f"{cost}, plus about a minute on a first run to decompose the mug for physics (figures: "
        "`python scripts/readme_figures.py`).",
        END,
    ])


def readme_block(text: str) -> str | None:
    m = re.search(re.escape(BEGIN) + r".*?" + re.escape(END), text, flags=re.S)
    return m.group(0) if m else None


def measure(num: int, seeds=(0,)) -> dict:
    """Every hand's demo at every seed (the hands side by side), pooled per hand: held grasps
    over ``num`` × seeds, with each run's wall and CPU seconds."""
    sys.path.insert(0, str(ROOT))
    hands = {hand: {"held": 0, "grasps": 0, "ok": 0, "per_seed": [], "wall_s": [], "cpu_s": [], "load_average": 0.0}
             for hand in HANDS}
    shown, sims = None, set()
    for seed in seeds:
        with tempfile.TemporaryDirectory(prefix="cmt-readme-") as work:
            started = {hand: start_demo(hand, Path(work), num, seed) for hand in HANDS}
            for hand in HANDS:
                s = finish_demo(hand, Path(work), *started[hand])
                sim = s.get("simulation") or {}
                held = round(float(sim.get("success", 0.0)) * s["grasps"])
                h = hands[hand]
                h["held"] += held
                h["grasps"] += s["grasps"]
                h["ok"] += s["ok"]
                h["per_seed"].append(held)
                h["wall_s"].append(s["wall_s"])
                if s.get("cpu_s") is not None:
                    h["cpu_s"].append(s["cpu_s"])
                h["load_average"] = max(h["load_average"], s["load_average"])
                sims.add(s.get("simulator"))
                if hand == SHOWN and shown is None:
                    shown = {"hand": hand, "seed": seed, "lines": console_lines(s)}
                print(f"{hand} seed {seed}: {held}/{s['grasps']} held, {s['wall_s']:.1f} s", file=sys.stderr)
    for h in hands.values():
        h["SR"] = f"{h['held'] / h['grasps']:.2f}"
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=ROOT).stdout.strip()
    return {"command": "python scripts/readme_figures.py", "commit": commit or None, "grasps": num,
            "seeds": list(seeds), "simulator": sims.pop() if len(sims) == 1 else "mixed",
            "machine": f"{os.cpu_count()} CPU cores", "hands": hands, "console": shown}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--check", action="store_true", help="only check that the README quotes docs/readme_figures.json")
    ap.add_argument("--render", action="store_true", help="rewrite the README's block from docs/readme_figures.json, no runs")
    ap.add_argument("--num", type=int, default=16, help="grasps per demo (default 16)")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2], help="demo seeds, pooled (default 0 1 2)")
    args = ap.parse_args(argv)
    if not args.check:
        if not args.render:
            doc = measure(args.num, args.seeds)
            FIGURES.write_text(json.dumps(doc, indent=1, ensure_ascii=False) + "\n")
        doc = json.loads(FIGURES.read_text())
        text = README.read_text()
        old = readme_block(text)
        if old is None:
            raise SystemExit(f"README.md has no {BEGIN} ... {END} block to fill")
        README.write_text(text.replace(old, render(doc)))
        print(("rewrote" if args.render else f"wrote {FIGURES.relative_to(ROOT)} and") + " the README's demo block")
    doc = json.loads(FIGURES.read_text())
    if readme_block(README.read_text()) != render(doc):
        print("README.md does not quote docs/readme_figures.json; run python scripts/readme_figures.py", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
