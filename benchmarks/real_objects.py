"""Transfers onto objects in their own frames: the demo mug moved anywhere, and real scans.

    OMP_NUM_THREADS=1 python benchmarks/real_objects.py [--hand shadowhand] [--num 8] [--checkpoint DIR] [--json]

The demo's template grasp ("hold the mug by its handle", ``cmt_core/assets/templates``) is
transferred with ``cmt transfer``'s defaults (frame alignment on) onto:

- the demo's novel mug (generated instance 7) as generated, in the template's frame;
- the same mug moved by random rigid transforms (rotation anywhere, up to ~0.5 m away);
- the YCB mug scan (``../shared/reference/objects/ycb/025_mug``) in the frame its file comes
  in, and the same scan lying on its side (up axis turned onto +y, then yawed);
- the YCB pitcher scan (``019_pitcher_base``), a real object with a handle, as it comes.

For each: SAPIEN success (lift), the share of grasps holding the handle (more than half
of the recovered hand's contact, points of contact >= 0.5, lies on the handle; the target's
handle points are those nearest to the template mug's labelled handle after alignment), the
sampled map's contact share on the handle, and the alignment's residual.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np
import torch

REFERENCE = Path(os.environ.get("CMT_REFERENCE_DIR", Path(__file__).resolve().parents[2] / "shared" / "reference"))


def rigid(seed: int) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    m = np.eye(4)
    m[:3, :3] = Rotation.random(random_state=seed).as_matrix()
    m[:3, 3] = np.random.default_rng(seed).normal(size=3) * 0.3
    return m


def on_side(yaw_deg: float = 70.0) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    m = np.eye(4)
    m[:3, :3] = (Rotation.from_euler("z", yaw_deg, degrees=True) * Rotation.from_euler("x", -90, degrees=True)).as_matrix()
    return m


def targets(num_moves: int):
    """(name, trimesh) of every target."""
    import trimesh

    from cmt_core.data.categories import generate
    from cmt_core.transfer.demo import TARGET_SEED

    mug = generate("mug", seed=TARGET_SEED).mesh
    yield "demo mug, template frame", mug
    for k in range(num_moves):
        moved = mug.copy()
        moved.apply_transform(rigid(k))
        yield f"demo mug, moved #{k}", moved
    scans = {"025_mug": "YCB mug", "019_pitcher_base": "YCB pitcher"}
    for sid, label in scans.items():
        path = REFERENCE / "objects" / "ycb" / sid / "nontextured.stl"
        if not path.is_file():
            print(f"skipping {label}: {path} not found (set CMT_REFERENCE_DIR)", file=sys.stderr)
            continue
        scan = trimesh.load(path, force="mesh")
        yield f"{label}, file frame", scan
        if sid == "025_mug":
            side = scan.copy()
            side.apply_transform(on_side())
            yield f"{label}, on its side", side


def handle_labels(template_points: np.ndarray, template_handle: np.ndarray, aligned_points: np.ndarray) -> np.ndarray:
    """(N,) bool: target points (already in the template's frame) nearest to a handle point."""
    d = torch.cdist(torch.as_tensor(aligned_points).float(), torch.as_tensor(template_points).float())
    return template_handle[d.argmin(1).numpy()]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--hand", default="shadowhand")
    ap.add_argument("--num", type=int, default=8, help="grasps per target (default 8)")
    ap.add_argument("--moves", type=int, default=3, help="random rigid moves of the demo mug (default 3)")
    ap.add_argument("--checkpoint", help="checkpoint (default: the shipped model)")
    ap.add_argument("--no-simulate", action="store_true")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)

    import warnings

    from cmt_core.data.categories.labelled import load_labelled
    from cmt_core.maps import maps_from_hand
    from cmt_core.transfer import TransferPipeline
    from cmt_core.transfer.assets import TEMPLATES_DIR, template_grasp_file
    from cmt_core.transfer.demo import DEMO_TASK

    torch.set_num_threads(1)
    pipe = TransferPipeline(checkpoint=args.checkpoint)
    template = template_grasp_file(args.hand) or template_grasp_file("shadowhand")
    labelled = load_labelled(TEMPLATES_DIR / "template_mug.ply")
    tcloud = pipe.load_object(TEMPLATES_DIR / "template_mug.ply", what="template")
    # per-point handle labels of the template cloud: the nearest labelled face's part
    import trimesh

    _, _, face = trimesh.proximity.closest_point(labelled.mesh, tcloud.points.numpy().astype(np.float64))
    handle = labelled.face_labels[face] == labelled.part_names.index("handle")

    rows = []
    for name, mesh in targets(args.moves):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = pipe.run(template, mesh, DEMO_TASK, hand=args.hand, num=args.num, simulate=not args.no_simulate)
        hand = res.hand
        al = res.alignment
        matrix = np.asarray(al["matrix"])
        own = res.target.points.numpy()
        aligned = own @ matrix[:3, :3].T + matrix[:3, 3]
        on_handle = handle_labels(tcloud.points.numpy(), handle, aligned)
        with torch.no_grad():
            got = maps_from_hand(hand, hand.forward(res.poses), res.target.points, res.target.normals)
        touch = got.contact.numpy() >= 0.5  # (B, N)
        share = (touch & on_handle[None]).sum(1) / np.maximum(touch.sum(1), 1)
        sampled = res.maps["contact"]
        sampled_share = float((sampled * on_handle[None]).sum() / max(sampled.sum(), 1e-9))
        sim = res.summary().get("simulation")
        rows.append({
            "target": name,
            "SR": None if sim is None else sim.get("success"),
            "on_handle": float((share > 0.5).mean()),
            "sampled_contact_on_handle": sampled_share,
            "handle_points": float(on_handle.mean()),
            "align": al["method"],
            "align_residual_mm": al["residual_m"] * 1000,
            "align_relative": al["relative_residual"],
        })
        if not args.json:
            r = rows[-1]
            sr = "-" if r["SR"] is None else f"{r['SR']:.2f}"
            print(f"{name:<28} SR {sr:>5}  on handle {r['on_handle']:.2f}  sampled on handle "
                  f"{r['sampled_contact_on_handle']:.2f}  align {r['align']:<8} {r['align_residual_mm']:.1f} mm "
                  f"({r['align_relative']:.2f})", flush=True)
    if args.json:
        json.dump({"hand": args.hand, "checkpoint": str(pipe.checkpoint_path), "num": args.num, "rows": rows},
                  sys.stdout, indent=2)
        print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
