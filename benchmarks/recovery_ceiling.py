"""How well recovery turns maps into grasps that hold, by where the maps come from.

    OMP_NUM_THREADS=1 python benchmarks/recovery_ceiling.py --reference DIR [--objects 025_mug ...]
        [--hands shadowhand inspire mano] [--num 16] [--energy physics|paper]
        [--selection physics|learned|energy] [--pair-candidates N] [--work DIR]
        [--out benchmarks/results/recovery_ceiling]

``--reference DIR`` is the folder holding ``objects/ycb`` (default ``$CMT_REFERENCE_DIR``).

For each real YCB object and each target hand, SAPIEN lift success (10 trials, default
physics) of grasps recovered from:

(a) **exact** maps of ShadowHand grasps that hold on that object (analytical synthesis,
    accepted by the same SAPIEN test; made once and kept in ``--work``), recovered as the
    same hand and as every other hand (started partly from the source's palm frame);
(b) the **copy**: the shipped template grasp's maps carried to each target point from its
    nearest template point (after the frame alignment ``cmt transfer`` uses);
(c) the **model**'s maps (the shipped model, ``cmt transfer``'s sampling).

Every row uses one selection budget: K candidates per returned grasp (``--samples`` map
samples × ``--restarts`` restarts for the model; 1 × K restarts for the deterministic exact
and copied maps), ranked by the ``physics`` rule (the penetration gate, then the energy;
``--selection`` picks another rule), never by the simulator. Success is reported with its
Wilson 95 % interval. Each finished cell is written to ``--work/cells_*.json`` at once, so an
interrupted run resumes where it stopped.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import warnings
from pathlib import Path

import torch

from cmt_core.intervals import wilson_interval as wilson

SOURCES = ("exact", "copy", "model")
HANDS = ("shadowhand", "inspire", "mano")  #: the default hands, in the order the table lists them
#: object → (shipped template task, task text)
OBJECTS = {
    "025_mug": ("hold_handle", "hold the mug by its handle"),
    "065-a_cups": ("wrap_body", "wrap your hand around the mug body"),
    "005_tomato_soup_can": ("wrap_body", "wrap your hand around the mug body"),
}


def held_sources(registry, simulator, mesh_path: Path, work: Path, num: int, seed: int):
    """ShadowHand grasps on the object that hold in SAPIEN (synthesised once, then read)."""
    from cmt_core.data.user_meshes import load_user_object
    from cmt_core.grasp_file import load_grasp_file, save_grasp_file
    from cmt_core.data.task_synthesis import synthesize_for_task
    from cmt_core.synthesis import SynthesisConfig

    out = work / f"sources_{mesh_path.parent.name}.json"
    if not out.is_file():
        hand = registry.load_hand("shadowhand")
        config = SynthesisConfig(progress=False).with_(restarts=64, max_rounds=4)
        gs = synthesize_for_task(hand, load_user_object(mesh_path), None, num=num, config=config,
                                 simulator=simulator, seed=seed, object_mesh=str(mesh_path))
        save_grasp_file(gs, out)
    return load_grasp_file(out)


def nearest_copy(template_points, template_maps, target_points):
    """The template's maps (K rows) at the nearest template point of every target point
    (normalised frames), as the model evaluation's copy baseline computes them."""
    from cmt_core.diffusion.evaluation import nearest_copy as copy_maps
    from cmt_core.maps import ObjectMaps

    k = template_maps.batch_size
    batch = {"template_points": template_points[None].float().expand(k, -1, -1),
             "target_points": target_points[None].float().expand(k, -1, -1),
             "template_contact": template_maps.contact, "template_part": template_maps.part,
             "template_direction": template_maps.direction}
    return ObjectMaps(*copy_maps(batch, normalise=True))


def recover_and_simulate(hand, cloud, maps, grasps: int, samples: int, config, simulator, selection: str,
                         init_poses=None):
    """Recover ``grasps`` grasps (``samples`` rows of ``maps`` each) as the pipeline does and
    lift them in SAPIEN."""
    from cmt_core.recovery.from_maps import build_targets
    from cmt_core.transfer.stages import recover_grasps

    sdf = cloud.sdf("grid", resolution=64)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # parts a hand lacks are mapped and reported elsewhere
        targets, _ = build_targets(hand, cloud.points, cloud.normals, maps)
        t0 = time.process_time()
        chosen = recover_grasps(hand, targets, cloud.points, cloud.normals, sdf, config, grasps, samples,
                                rule=selection, init_poses=init_poses)
        cpu = time.process_time() - t0
    results = simulator.evaluate(hand, chosen.poses.cpu(), cloud.mesh, protocol="lift", trials=10)
    held = [bool(r.success) for r in results]
    contact_only = sum(bool(i["contact_only"]) for i in chosen.info)
    return held, cpu, contact_only


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--objects", nargs="+", default=list(OBJECTS), choices=list(OBJECTS))
    ap.add_argument("--hands", nargs="+", default=list(HANDS))
    ap.add_argument("--sources", nargs="+", default=["exact", "copy", "model"], choices=["exact", "copy", "model"])
    ap.add_argument("--num", type=int, default=16, help="grasps per cell (default 16)")
    ap.add_argument("--restarts", type=int, default=3, help="restarts per map sample (default 3)")
    ap.add_argument("--samples", type=int, default=2, help="model map samples per grasp (default 2)")
    ap.add_argument("--energy", choices=["physics", "paper"], default="physics")
    ap.add_argument("--selection", choices=["physics", "learned", "energy"], default=None,
                    help="how each grasp's candidates are ranked (default: physics; energy with --energy paper)")
    ap.add_argument("--pair-candidates", type=int, default=None, metavar="N",
                    help="E_open's candidate pairs per pose (default: the recovery's own; 0: active pairs fixed "
                         "between searches, the earlier recovery)")
    ap.add_argument("--work", default="cmt_ceiling_work", help="held source grasps and finished cells")
    ap.add_argument("--out", default=None, help="write OUT.json and OUT.md")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--reference", default=None,
                    help="root of the reference data, YCB scans in DIR/objects/ycb (default: $CMT_REFERENCE_DIR)")
    ap.add_argument("--ycb", default=None, help="the YCB scans' folder itself (default: $CMT_YCB)")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)

    from cmt_core.grasp_file import load_grasp_file
    from cmt_core.io import atomic_write_text
    from cmt_core.maps import ObjectMaps, maps_from_hand
    from cmt_core.objects.cloud import ObjectCloud
    from cmt_core.recovery.config import RecoveryConfig
    from cmt_core.recovery.init import palm_aligned_pose
    from cmt_core.transfer import TransferConfig, TransferPipeline
    from cmt_core.transfer.assets import template_grasp_file

    from cmt_core.bench.data import ycb_root

    ycb = ycb_root(args.ycb, args.reference)
    if ycb is None or not ycb.is_dir():
        print(f"recovery_ceiling: no YCB scans {'at ' + str(ycb) if ycb else 'named'}: pass --reference DIR "
              "(the folder holding objects/ycb), --ycb DIR, or set CMT_REFERENCE_DIR", file=sys.stderr)
        return 1
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    selection = args.selection or ("physics" if args.energy == "physics" else "energy")
    stem = f"cells_{args.energy}" if args.selection is None else f"cells_{args.energy}_{selection}"
    if args.pair_candidates is not None:
        stem += f"_pairs{args.pair_candidates}"
    cells_file = work / f"{stem}.json"
    cells = json.loads(cells_file.read_text()) if cells_file.is_file() else {}
    k = args.samples * args.restarts
    pipe = TransferPipeline(config=TransferConfig(samples_per_grasp=args.samples))
    registry = pipe.registry
    simulator = registry.load_simulator("sapien")
    extra = {} if args.pair_candidates is None else {"pair_candidates": args.pair_candidates}
    # deterministic maps: K restarts
    det_config = RecoveryConfig.preset(args.energy, restarts=k, seed=args.seed, **extra)
    model_config = RecoveryConfig.preset(args.energy, restarts=args.restarts, seed=args.seed, **extra)

    def done(key, held, cpu, contact_only):
        cells[key] = {"held": int(sum(held)), "n": len(held), "cpu_s_per_grasp": cpu / max(1, len(held)),
                      "contact_only": contact_only, "candidates": k}
        atomic_write_text(cells_file, json.dumps(cells, indent=1) + "\n")
        lo, hi = wilson(sum(held), len(held))
        print(f"{key}: {sum(held)}/{len(held)} held [{lo:.2f}, {hi:.2f}], {cells[key]['cpu_s_per_grasp']:.2f} "
              "CPU s/grasp", flush=True)

    for obj in args.objects:
        slug, task = OBJECTS[obj]
        mesh = ycb / obj / "nontextured.stl"
        if "exact" in args.sources:
            sources = held_sources(registry, simulator, mesh, work, args.num, args.seed)
            source_hand = registry.load_hand(sources.hand)
            src_poses = sources.poses(source_hand)
            cloud = ObjectCloud.from_file(mesh, pipe.num_points, seed=args.seed)
            with torch.no_grad():
                exact = maps_from_hand(source_hand, source_hand.forward(src_poses), cloud.points, cloud.normals)
            exact = ObjectMaps(exact.contact.float(), exact.part.long(), exact.direction.float())
            for name in args.hands:
                key = f"{obj}/exact/{sources.hand}->{name}"
                if key in cells or src_poses.shape[0] == 0:
                    continue
                hand = pipe.hand(name)
                start = palm_aligned_pose(source_hand, src_poses, hand)
                held, cpu, co = recover_and_simulate(hand, cloud, exact, src_poses.shape[0], 1, det_config, simulator,
                                                     selection, init_poses=start)
                done(key, held, cpu, co)
        for name in args.hands:
            template = template_grasp_file(name, slug)
            if template is None:
                continue
            grasps = load_grasp_file(template)
            tcloud = pipe.load_object(grasps.object_path(), scale=grasps.object_scale, what="template")
            _, target = pipe.align_target(tcloud, pipe.load_object(mesh))
            tmaps = pipe.template_maps(grasps, tcloud)
            hand = pipe.hand(name)
            rows = torch.arange(args.num) % tmaps.batch_size
            key = f"{obj}/copy/{name}"
            if "copy" in args.sources and key not in cells:
                copied = nearest_copy(tcloud.points, tmaps, target.points)[rows]
                done(key, *recover_and_simulate(hand, target, copied, args.num, 1, det_config, simulator, selection))
            key = f"{obj}/model/{name}"
            if "model" in args.sources and key not in cells:
                per = torch.arange(args.num * args.samples) // args.samples % tmaps.batch_size
                g = torch.Generator().manual_seed(args.seed)
                sampled = pipe.sample_maps(tcloud, tmaps, target, task, per, g)
                done(key, *recover_and_simulate(hand, target, sampled, args.num, args.samples, model_config,
                                                simulator, selection))
    if args.out:
        write_report(cells, Path(args.out), args, k)
    return 0


def _row_order(item):
    """Objects in :data:`OBJECTS` order; per object the exact maps first, then each hand's copy
    and model rows."""
    obj, source, hand = item[0].split("/")
    target = hand.split("->")[-1]
    return (list(OBJECTS).index(obj) if obj in OBJECTS else len(OBJECTS), obj, source != "exact",
            HANDS.index(target) if target in HANDS else len(HANDS), target, SOURCES.index(source))


def write_report(cells: dict, out: Path, args, k: int) -> None:
    """OUT.json (the cells) and OUT.md (one table: object, maps, hand, held, interval)."""
    from cmt_core.io import atomic_write_text

    rule = args.selection or ("physics" if args.energy == "physics" else "energy")
    pairs = ""
    if args.pair_candidates is not None:
        fixed = " (fixed active pairs)" if args.pair_candidates == 0 else ""
        pairs = f", E_open candidate pairs {args.pair_candidates}{fixed}"
    lines = [f"Recovery energy `{args.energy}`{pairs}, K candidates per returned grasp, selection by the `{rule}` "
             "rule; SAPIEN lift, 10 trials, default physics.", "",
             "| object | maps | hand | held | SR [95 % CI] | K | CPU s / grasp | contact-only |",
             "|---|---|---|---|---|---|---|---|"]
    for key, c in sorted(cells.items(), key=_row_order):
        obj, source, hand = key.split("/")
        lo, hi = wilson(c["held"], c["n"])
        lines.append(f"| {obj} | {source} | {hand} | {c['held']}/{c['n']} | {c['held'] / max(1, c['n']):.2f} "
                     f"[{lo:.2f}, {hi:.2f}] | {c.get('candidates', k)} | {c['cpu_s_per_grasp']:.2f} | "
                     f"{c['contact_only']} |")
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out.with_suffix(".json"), json.dumps({"energy": args.energy, "selection": rule,
                                                            "pair_candidates": args.pair_candidates,
                                                            "cells": cells}, indent=1) + "\n")
    atomic_write_text(out.with_suffix(".md"), "\n".join(lines) + "\n")


if __name__ == "__main__":
    sys.exit(main())
