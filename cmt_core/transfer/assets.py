"""Shipped demo templates: one grasp file per built-in hand on the generated mug instance 0.

Regenerate them (analytical synthesis on mug instance 0; every kept grasp obeys the template
rule of :mod:`cmt_core.transfer.template_rule`: it holds in the SAPIEN lift test in 8 of 10
trials, the thumb touches, three or more parts touch)::

    python -m cmt_core.transfer.assets --build                 # both mug tasks for every built-in hand
                                                               # (none is written where no grasp obeys the rule)
    python -m cmt_core.transfer.assets --from-dataset DIR      # copy from a `cmt data build` folder
    python -m cmt_core.transfer.assets --from-dataset shipped_work/hands --hands mano --task wrap_body

Each grasp file names its object as ``template_mug.ply``, which ships beside it (the
generated mug instance 0, labelled: ``template_mug.json``), so a shipped template runs on its
own; the files keep the simulator's verdicts and are small.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

TEMPLATES_DIR = Path(__file__).resolve().parent.parent / "assets" / "templates"
DEMO_HANDS = ("shadowhand", "inspire", "mano")
CATEGORY = "mug"
TASK_SLUG = "hold_handle"
#: the mug tasks a template ships for, per built-in hand
TEMPLATE_TASKS = ("hold_handle", "wrap_body")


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


#: synthesis settings of --build: more restarts and rounds than the dataset profile; the
#: simulator accepts BUILD_CANDIDATES grasps, of which the BUILD_NUM best obeying the
#: template rule are kept
BUILD_NUM = 2
BUILD_CANDIDATES = 8
BUILD_RESTARTS = 48
BUILD_ROUNDS = 4
BUILD_SIMULATOR = "sapien"
BUILD_SEED = 0
BUILD_POINTS = 2048


def build_source() -> str:
    """The ``source`` note of a template made by :func:`build_templates`."""
    return (f"python -m cmt_core.transfer.assets --build (synthesize_for_task: num {BUILD_CANDIDATES}, restarts "
            f"{BUILD_RESTARTS}, rounds {BUILD_ROUNDS}, simulator {BUILD_SIMULATOR}, seed {BUILD_SEED}; the "
            f"{BUILD_NUM} best obeying the template rule kept)")


def build_templates(work: str | Path, hands=DEMO_HANDS, *, dest: str | Path | None = None,
                    config=None, tasks=TEMPLATE_TASKS) -> list[Path]:
    """Synthesise the template grasps of ``hands`` on mug instance 0 and copy them in.

    Each hand's grasp file is written to ``work`` first, then copied into ``dest`` (default: the
    shipped assets) with the object renamed to ``template_mug.ply``, which is saved there too.
    config: a :class:`~cmt_core.synthesis.SynthesisConfig` (default: the ``BUILD_*`` settings).
    """
    from ..data.categories import generate
    from ..data.tasks import tasks_for
    from ..data.user_meshes import load_user_object
    from ..errors import CmtError
    from ..grasp_file import atomic_write_text, save_grasp_file
    from ..plugins import build_registry
    from ..data.task_synthesis import synthesize_for_task
    from ..synthesis import SynthesisConfig

    work = Path(work)
    work.mkdir(parents=True, exist_ok=True)
    dest = TEMPLATES_DIR if dest is None else Path(dest)
    mesh = dest / "template_mug.ply"  # shipped too: the templates' own object
    dest.mkdir(parents=True, exist_ok=True)
    generate(CATEGORY, seed=0).save(mesh)
    registry = build_registry()
    simulator = registry.load_simulator(BUILD_SIMULATOR)
    if config is None:
        config = SynthesisConfig(progress=False).with_(restarts=BUILD_RESTARTS, max_rounds=BUILD_ROUNDS)
    target = load_user_object(mesh)
    written = []
    for slug in tasks:
        task = next(t for t in tasks_for(CATEGORY) if t.name == slug)
        for hand in hands:
            out = work / f"{CATEGORY}_{slug}_{hand}.json"
            model = registry.load_hand(hand)
            gs = synthesize_for_task(model, target, task.text, num=BUILD_CANDIDATES, config=config,
                                     simulator=simulator, points=BUILD_POINTS, seed=BUILD_SEED,
                                     object_mesh=os.path.relpath(mesh.resolve(), out.resolve().parent))
            keep = _keep_by_rule(model, gs, simulator, mesh)
            if not keep:
                # a hand may not reach the rule on a task (Inspire's short coupled fingers round
                # the mug body): no template is shipped for it rather than a weak one
                print(f"{out.name}: no {hand} grasp for {slug!r} obeys the template rule (synthesis "
                      f"{gs.extra.get('synthesis')}); none written (change BUILD_SEED or raise BUILD_RESTARTS / "
                      "BUILD_ROUNDS)", flush=True)
                continue
            gs.grasps = keep
            save_grasp_file(gs, out)
            doc = json.loads(out.read_text(encoding="utf-8"))
            doc["object"] = {"mesh": "template_mug.ply", "scale": 1.0}
            doc["source"] = build_source()
            dst = dest / out.name
            atomic_write_text(dst, json.dumps(doc, indent=1) + "\n")
            written.append(dst)
            print(f"{dst.name}: kept {len(keep)} of {len(gs.extra.get('rule', []))} simulator-accepted grasps "
                  f"(rule: {gs.extra.get('rule')})", flush=True)
    if not written:
        raise CmtError("no template grasp obeys the template rule; change BUILD_SEED or raise BUILD_RESTARTS / "
                       "BUILD_ROUNDS")
    return written


def _keep_by_rule(hand, grasps, simulator, mesh: Path) -> list:
    """The :data:`BUILD_NUM` grasps of ``grasps`` that obey the template rule, best first
    (most lift trials held, then most parts touching); the verdicts go into each grasp's
    metrics and the set's ``extra["rule"]``."""
    from ..objects.cloud import ObjectCloud
    from .template_rule import template_verdicts

    if not grasps.grasps:
        grasps.extra["rule"] = []
        return []
    cloud = ObjectCloud.from_file(mesh, BUILD_POINTS, seed=BUILD_SEED)
    verdicts = template_verdicts(hand, grasps.poses(hand), cloud, simulator, seed=BUILD_SEED)
    grasps.extra["rule"] = [v.to_dict() for v in verdicts]
    ranked = sorted((i for i, v in enumerate(verdicts) if v.ok),
                    key=lambda i: (-verdicts[i].trial_rate, -verdicts[i].contact_parts))
    keep = []
    for i in ranked[:BUILD_NUM]:
        g = grasps.grasps[i]
        g.metrics = {**(g.metrics or {}), "template_rule": verdicts[i].to_dict()}
        keep.append(g)
    return keep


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
        import torch

        torch.set_num_threads(1)  # small batches: one thread per process is fastest
        written = build_templates(args.work, args.hands)
    else:
        written = copy_from_dataset(args.from_dataset, args.hands, args.task)
    for path in written:
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
