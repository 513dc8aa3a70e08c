"""Ground-truth grasps of a dataset: template grasps synthesised for a task, carried to
each target instance and refined there.

A template grasp is carried through the category's canonical frame (all instances share its
axes, bounding-box centre at the origin), shifted by the offset between the two instances'
allowed-part centroids, then refined on the target by the template's energy (a few
jittered restarts, a shorter run) and accepted by the same filters and simulator. Where no
restart is accepted, a grasp synthesised afresh on the target may replace it (its metrics
say ``source: "synthesised"``); such a grasp is no transfer of the template grasp.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from torch import Tensor

from ..grasp_file import GraspSet, load_grasp_file
from ..synthesis import GraspSynthesis, SynthesisConfig, TaskRegion


def task_parts(task) -> list[str] | None:
    """The parts a task may touch (None: a task-free item, any part)."""
    return None if task is None else list(task.parts)


def task_synthesis(hand, cloud, labelled, task, cfg: SynthesisConfig, simulator=None) -> GraspSynthesis:
    """Synthesis of ``hand`` grasps on one instance (its ``cloud`` and labelled mesh) for
    ``task`` (a :class:`~cmt_core.data.tasks.Task` or None), accepted by ``simulator``."""
    approach = None if task is None else task.approach
    region = TaskRegion.from_labelled_mesh(labelled, task_parts(task), approach=approach, n=cfg.region_points, seed=0)
    return GraspSynthesis(hand, cloud, region, cfg, simulator=simulator)


def part_centroid(labelled, parts: list[str] | None, n: int = 2048) -> np.ndarray:
    """(3,) centroid of ``n`` surface samples of the mesh on ``parts`` (all parts for None);
    the origin when none of them is present. Metres, the instance's frame."""
    pts, labels = labelled.sample_points(n, seed=0)
    if parts is not None:
        ids = [labelled.part_names.index(p) for p in parts if p in labelled.part_names]
        pts = pts[np.isin(labels, ids)]
    return pts.mean(0) if len(pts) else np.zeros(3)


def load_ground_truth(path: Path, hand) -> GraspSet | None:
    """The grasp file of a finished stage, or None when it is missing, unreadable, does not
    fit ``hand`` (joints by name, within limits) or has no synthesis record."""
    if not path.is_file():
        return None
    try:
        gs = load_grasp_file(path)
        gs.poses(hand)
        if "synthesis" not in gs.extra:
            return None
        return gs
    except Exception:
        return None


def carry_grasps(synth: GraspSynthesis, template_poses: Tensor, shift: np.ndarray, *, refine_steps: int,
                 refine_copies: int, fresh_fallback: bool, seed: int) -> tuple[Tensor | list, list[dict], dict]:
    """Carry K template grasps to the target of ``synth`` and refine them there.

    ``template_poses``: (K, 9 + D) in the shared canonical frame; ``shift``: (3,) metres
    added to each wrist position (target minus template part centroid). Returns the
    accepted poses (M, 9 + D) (``[]`` when none), their M metric dicts (each with
    ``template_grasp``: the row of the template grasp it comes from, and ``source``:
    ``"carried"`` or ``"synthesised"``) and a summary (attempted, accepted, yield, counts
    per source, rejections, simulator).
    """
    k = int(template_poses.shape[0])
    carried = template_poses.clone()
    carried[:, 0:3] = carried[:, 0:3] + torch.as_tensor(shift, dtype=carried.dtype)
    best, metrics, res = synth.refine(carried, copies=refine_copies, steps=refine_steps, seed=seed)
    attempted, accepted = res.attempted, res.accepted
    rejected = {f"refine_{r}": n for r, n in res.rejected.items()}
    missing = [j for j in range(k) if best[j] is None]
    if missing and fresh_fallback:
        fresh = synth.run(len(missing), seed=seed + 1)
        attempted += fresh.attempted
        accepted += fresh.accepted
        rejected.update({f"fresh_{r}": n for r, n in fresh.rejected.items()})
        for j, pose, m in zip(missing, fresh.poses, fresh.metrics):
            best[j], metrics[j] = pose, m
    rows = [j for j in range(k) if best[j] is not None]
    poses = torch.stack([best[j] for j in rows]) if rows else []
    mets = [dict(metrics[j], template_grasp=j) for j in rows]
    summary = {"attempted": attempted, "accepted": accepted, "yield": round(accepted / attempted, 4) if attempted else 0.0,
               "carried": sum(1 for m in mets if m.get("source") == "carried"),
               "synthesised": sum(1 for m in mets if m.get("source") == "synthesised"),
               "rejected": dict(sorted(rejected.items())), "simulator": res.simulator}
    return poses, mets, summary


def label_points(labelled, points: np.ndarray) -> np.ndarray:
    """(N, 3) points on the mesh → (N,) part label of the closest face."""
    import trimesh

    _, _, tri = trimesh.proximity.closest_point(labelled.mesh, points)
    return np.asarray(labelled.face_labels)[np.asarray(tri)].astype(np.int64)
