"""Write the joint mapping tables of the dataset importers from the datasets' hand models.

    python tools/importers/derive_tables.py --dexgraspnet-mjcf DGN/grasp_generation/mjcf/shadow_hand_wrist_free.xml \
        --dexgraspbench-mjcf DGB/assets/hand/shadow/right_hand.xml [--check]

Each model is read with cmt's MJCF reader and mapped onto cmt's ShadowHand by forward
kinematics (``cmt_core.importers.conventions.derive_mapping``); the table goes to
``cmt_core/importers/tables/<dataset>_shadowhand.json`` with the worst link and fingertip
disagreement over 200 random poses. ``--check`` compares instead of writing.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import torch

from cmt_core import build_registry
from cmt_core.importers.conventions import TABLES, derive_mapping, fk_disagreement, random_source_poses
from cmt_core.importers.mjcf import MjcfModel
from cmt_core.io import atomic_write_text


def table(dataset: str, mjcf: Path, hand) -> dict:
    model = MjcfModel(mjcf)
    mapping = derive_mapping(model, hand, dataset)
    check = fk_disagreement(model, mapping, hand, random_source_poses(model, 200, seed=1))
    mapping.notes.update(
        worst_link_mm={k: round(v * 1000, 2) for k, v in check["links"].items()},
        worst_fingertip_mm={k: round(v * 1000, 2) for k, v in check["fingertips"].items()},
        poses_checked=200,
    )
    return mapping.to_dict()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dexgraspnet-mjcf", type=Path)
    ap.add_argument("--dexgraspbench-mjcf", type=Path)
    ap.add_argument("--check", action="store_true", help="compare with the committed tables instead of writing")
    args = ap.parse_args()
    hand = build_registry().load_hand("shadowhand", dtype=torch.float64)
    status = 0
    for dataset, mjcf in (("dexgraspnet", args.dexgraspnet_mjcf), ("dexgraspbench", args.dexgraspbench_mjcf)):
        if mjcf is None:
            continue
        doc = table(dataset, mjcf, hand)
        path = TABLES / f"{dataset}_shadowhand.json"
        text = json.dumps(doc, indent=1) + "\n"
        if args.check:
            same = path.is_file() and json.loads(path.read_text())["joints"] == doc["joints"]
            print(f"{path.name}: {'matches' if same else 'DIFFERS'}")
            status |= 0 if same else 1
        else:
            atomic_write_text(path, text)
            print(f"wrote {path}: worst {max(doc['notes']['worst_link_mm'].values())} mm (links), "
                  f"{max(doc['notes']['worst_fingertip_mm'].values())} mm (fingertips)")
    return status


if __name__ == "__main__":
    sys.exit(main())
