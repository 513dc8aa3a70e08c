"""Shipped demo templates: one grasp file per built-in hand on the generated mug instance 0.

Regenerate them (analytical synthesis on mug instance 0, accepted by the geometric simulator)::

    python -m cmt_core.transfer.assets --build                 # `cmt synthesize` per hand, then copy
    python -m cmt_core.transfer.assets --from-dataset DIR      # copy from a `cmt data build` folder
    python -m cmt_core.transfer.assets --from-dataset shipped_work/hands --hands mano --task wrap_body

Each grasp file names its object as ``template_mug.ply``, which ships beside it (the
generated mug instance 0, labelled: ``template_mug.json``), so a shipped template runs on its
own; the files keep the simulator's verdicts and are small.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

TEMPLATES_DIR = Path(__file__).resolve().parent.parent / "assets" / "templates"
DEMO_HANDS = ("shadowhand", "inspire", "mano")
CATEGORY = "mug"
TASK_SLUG = "hold_handle"


def template_grasp_file(hand: str, task: str = TASK_SLUG) -> Path | None:
    """The shipped template grasp file of ``hand`` for the mug task ``task``, or None."""
    path = TEMPLATES_DIR / f"{CATEGORY}_{task}_{hand}.json"
    return path if path.is_file() else None


def copy_from_dataset(dataset: str | Path, hands=DEMO_HANDS, task: str = TASK_SLUG) -> list[Path]:
    """Copy ``grasps/mug/<task>/<hand>/mug_0000.json`` of a dataset into the assets."""
    from ..errors import CmtError
    from ..grasp_file import atomic_write_text

    dataset = Path(dataset)
    TEMPLATES_DIR.mkdir(parents=True, exist_ok=True)
    written = []
    for hand in hands:
        src = dataset / "grasps" / CATEGORY / task / hand / f"{CATEGORY}_0000.json"
        if not src.is_file():
            raise CmtError(f"{src} does not exist; build it with `cmt data build --out {dataset} --hands {hand} "
                           f"--profile transfer --categories {CATEGORY}`")
        doc = json.loads(src.read_text(encoding="utf-8"))
        if not doc.get("grasps"):
            raise CmtError(f"{src} holds no accepted grasp; rebuild with another --seed")
        doc["object"] = {"mesh": "template_mug.ply", "scale": 1.0}
        profile = (json.loads((dataset / "dataset.json").read_text()).get("profile") or {}).get("name", "?") \
            if (dataset / "dataset.json").is_file() else "?"
        doc["source"] = f"cmt data build --profile {profile} --categories {CATEGORY} (template instance 0)"
        dst = TEMPLATES_DIR / f"{CATEGORY}_{task}_{hand}.json"
        atomic_write_text(dst, json.dumps(doc, indent=1) + "\n")
        written.append(dst)
    return written


#: synthesis settings of --build: more restarts and rounds than the dataset profile, since
#: a single accepted template grasp per hand is all the demo needs
BUILD_ARGS = ("--num", "2", "--restarts", "32", "--rounds", "3", "--simulator", "geometry", "--seed", "0")


def build_templates(work: str | Path, hands=DEMO_HANDS) -> list[Path]:
    """Synthesise the template grasps of ``hands`` on mug instance 0 and copy them in."""
    from ..cli import main as cmt_main
    from ..data.categories import generate
    from ..data.tasks import tasks_for
    from ..errors import CmtError
    from ..grasp_file import atomic_write_text

    work = Path(work)
    work.mkdir(parents=True, exist_ok=True)
    mesh = TEMPLATES_DIR / "template_mug.ply"  # shipped too: the templates' own object
    TEMPLATES_DIR.mkdir(parents=True, exist_ok=True)
    generate(CATEGORY, seed=0).save(mesh)
    task = next(t for t in tasks_for(CATEGORY) if t.name == TASK_SLUG)
    TEMPLATES_DIR.mkdir(parents=True, exist_ok=True)
    written = []
    for hand in hands:
        out = work / f"{CATEGORY}_{TASK_SLUG}_{hand}.json"
        rc = cmt_main(["synthesize", "--hand", hand, "--object", str(mesh), "--task", task.text, *BUILD_ARGS,
                       "--out", str(out), "--no-progress"])
        if rc:
            raise CmtError(f"synthesis of the {hand} template failed (exit {rc})")
        doc = json.loads(out.read_text(encoding="utf-8"))
        if not doc.get("grasps"):
            raise CmtError(f"no {hand} template grasp was accepted; rerun with another --seed")
        doc["object"] = {"mesh": "template_mug.ply", "scale": 1.0}
        doc["source"] = "python -m cmt_core.transfer.assets --build (cmt synthesize " + " ".join(BUILD_ARGS) + ")"
        dst = TEMPLATES_DIR / out.name
        atomic_write_text(dst, json.dumps(doc, indent=1) + "\n")
        written.append(dst)
    return written


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m cmt_core.transfer.assets", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--from-dataset", metavar="DIR", help="copy the templates from a `cmt data build` folder")
    g.add_argument("--build", action="store_true", help="synthesise the templates on mug instance 0, then copy")
    p.add_argument("--hands", nargs="+", default=list(DEMO_HANDS))
    p.add_argument("--task", default=TASK_SLUG, help=f"mug task of --from-dataset (default {TASK_SLUG})")
    p.add_argument("--work", default="cmt_templates_work", help="working folder for --build")
    args = p.parse_args(argv)
    if args.build:
        written = build_templates(args.work, args.hands)
    else:
        written = copy_from_dataset(args.from_dataset, args.hands, args.task)
    for path in written:
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
