"""One benchmark cell: the loaded hands, pipelines and clouds a run shares, the evaluation
of a method's grasps, and the cell's record.

A record (``OUT/records/<key>.json``) holds the cell, its seed, the simulator and either the
per-grasp figures (penetration, coverage, contact error against the dataset's ground-truth
grasps, one success per simulator protocol) with the method's and the simulation's wall
time, or why the cell was skipped or failed.
"""

from __future__ import annotations

import time
import traceback
from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch

from ..data.dataset import WorkItem
from ..errors import CmtError
from ..io import stable_seed
from .data import BenchData
from .methods import run_method
from .plan import BenchOptions, Cell
from .profiles import BenchProfile

RECORD_FORMAT = "cmt-bench-record/1"


class BenchContext:
    """Loaded hands, pipelines and clouds shared by the cells of one run."""

    def __init__(self, profile: BenchProfile, opts: BenchOptions, registry):
        from ..recovery.config import RecoveryConfig

        self.profile = profile
        self.opts = opts
        self.registry = registry
        self._hands: dict = {}
        self._pipes: dict = {}
        self._clouds: dict = {}
        t = profile.transfer
        self.recovery_config = RecoveryConfig.preset("physics", steps=t.recovery_steps, restarts=t.recovery_restarts)
        #: the deterministic maps of the nearest-neighbour copy get the whole budget as restarts
        self.copy_recovery_config = RecoveryConfig.preset("physics", steps=t.recovery_steps,
                                                          restarts=t.candidates_per_grasp)
        spec, note = registry.choose_simulator(opts.simulator)
        self.simulator_name = spec.name
        self.simulator_note = note
        self._sim = None

    def seed(self, cell: Cell) -> int:
        return stable_seed(self.profile.seed, cell.key)

    def hand(self, name: str):
        if name not in self._hands:
            self._hands[name] = self.registry.load_hand(name, device=self.profile.device)
        return self._hands[name]

    def simulator(self):
        if self._sim is None:
            self._sim = self.registry.load_simulator(self.simulator_name)
        return self._sim

    def checkpoint_for(self, ablation) -> str | None:
        if ablation is None or not ablation.needs_training:
            return self.opts.checkpoint
        ck = self.opts.ablation_checkpoint(ablation.name)
        if ck is None:
            raise CmtError(f"ablation {ablation.name!r} is not trained")
        return str(ck)

    def pipeline(self, ablation):
        """A :class:`TransferPipeline` for the main model (``ablation`` None) or an ablation."""
        from ..transfer import TransferConfig, TransferPipeline

        key = None if ablation is None else ablation.name
        if key not in self._pipes:
            t = self.profile.transfer
            cfg = TransferConfig(num_points=t.num_points, sampler_steps=t.sampler_steps, recovery=self.recovery_config,
                                 samples_per_grasp=t.samples_per_grasp, selection="physics",
                                 use_filter=True if ablation is None else ablation.use_filter)
            if ablation is not None and ablation.recovery == "paper":
                cfg = TransferConfig.paper(num_points=t.num_points, sampler_steps=t.sampler_steps)
            pipe = TransferPipeline(checkpoint=self.checkpoint_for(ablation), registry=self.registry,
                                    device=self.profile.device, config=cfg, hands=self._hands)
            self._pipes[key] = pipe
        return self._pipes[key]

    # ------------------------------------------------------------------ objects
    def mesh(self, cell: Cell):
        key = ("mesh", cell.mesh)
        if key not in self._clouds:
            import trimesh

            from ..objects.cloud import prepare_mesh

            m = trimesh.load(cell.mesh, force="mesh")
            if cell.source == "ycb":
                m = _canonical_pose(m, cell.long_axis)
            self._clouds[key] = prepare_mesh(m, f"object {Path(cell.mesh).name!r}", 1.0)
        return self._clouds[key]

    def _npz_cloud(self, path: str, mesh):
        from ..objects.cloud import ObjectCloud

        with np.load(path, allow_pickle=False) as z:
            return ObjectCloud(torch.as_tensor(z["points"], dtype=torch.float32), torch.as_tensor(z["normals"], dtype=torch.float32),
                               mesh=mesh, source=path)

    def eval_cloud(self, cell: Cell):
        """The target's evaluation cloud: the data set's (the GT maps' points) or, for a
        real object, ``eval_points`` fresh samples."""
        key = ("eval", cell.mesh)
        if key not in self._clouds:
            from ..objects.cloud import ObjectCloud

            mesh = self.mesh(cell)
            if cell.cloud is not None and Path(cell.cloud).is_file():
                self._clouds[key] = self._npz_cloud(cell.cloud, mesh)
            else:
                self._clouds[key] = ObjectCloud.from_mesh(mesh, self.profile.eval_points, seed=0, source=cell.mesh)
        return self._clouds[key]

    def transfer_cloud(self, cell: Cell, n: int | None = None):
        """The target as the transfer methods see it: ``n`` points (the model's N)."""
        from ..objects.cloud import ObjectCloud

        n = int(n or self.profile.transfer.num_points or self.profile.eval_points)
        key = ("transfer", cell.mesh, n)
        if key not in self._clouds:
            self._clouds[key] = ObjectCloud.from_mesh(self.mesh(cell), n, seed=0, source=cell.mesh)
        return self._clouds[key]

    def template_cloud(self, cell: Cell):
        key = ("template", cell.template_cloud)
        if key not in self._clouds:
            import trimesh

            self._clouds[key] = self._npz_cloud(cell.template_cloud, trimesh.load(cell.template_object, force="mesh"))
        return self._clouds[key]


def _canonical_pose(mesh, long_axis: str | None):
    """Centre a scanned mesh on its bounding-box centre and turn its longest extent onto
    ``long_axis`` (a coarse stand-in for the category's canonical frame)."""
    m = mesh.copy()
    m.apply_translation(-(m.bounds[0] + m.bounds[1]) / 2)
    if long_axis is not None:
        src = int(np.argmax(m.bounds[1] - m.bounds[0]))
        dst = "xyz".index(long_axis)
        if src != dst:
            rot = np.eye(3)
            rot[[src, dst]] = rot[[dst, src]]  # swap two axes (a reflection) ...
            rot[3 - src - dst] *= -1  # ... and flip the third: a proper rotation
            tf = np.eye(4)
            tf[:3, :3] = rot
            m.apply_transform(tf)
    return m


# ----------------------------------------------------------------------------- one cell
def evaluate_cell(ctx: BenchContext, cell: Cell, poses: torch.Tensor) -> tuple[list[dict], float]:
    """Per-grasp figures (penetration, coverage, contact error, one success per protocol)
    and the simulation's wall time."""
    from ..maps import maps_from_hand
    from ..metrics import contact_error, evaluate_grasps
    from ..sim.parallel import EvaluationJob, evaluate_parallel

    hand = ctx.hand(cell.hand)
    cloud = ctx.eval_cloud(cell)
    poses = poses.to(hand.device, hand.dtype)
    with torch.no_grad():
        state = hand.forward(poses)
        gm = evaluate_grasps(hand, state, cloud.points, cloud.sdf())
        rows = gm.to_dicts()
        gt = _gt_contact(cell, cloud.num_points)
        if gt is not None:
            got = maps_from_hand(hand, state, cloud.points, cloud.normals).contact
            err = torch.stack([contact_error(got, g) for g in torch.as_tensor(gt)], 1).amin(1)  # nearest GT grasp
            for r, e in zip(rows, err.tolist()):
                r["contact_error"] = float(e)
    t0 = time.perf_counter()
    for prot in ctx.profile.protocols:
        job = EvaluationJob(hand=hand.name, simulator=ctx.simulator_name, protocol=prot, seed=ctx.seed(cell),
                            trials=ctx.profile.lift_trials if prot == "lift" else None)
        res = evaluate_parallel(ctx.registry, job, poses.detach().cpu(), cloud.mesh, hand=hand, simulator=ctx.simulator())
        for r, s in zip(rows, res):
            r[f"{prot}_success"] = bool(s.success)
            r[f"{prot}_trial_rate"] = float(s.success_rate)
            if s.error:
                r[f"{prot}_error"] = s.error
    return rows, time.perf_counter() - t0


def _gt_contact(cell: Cell, n: int) -> np.ndarray | None:
    if cell.gt_maps is None or not Path(cell.gt_maps).is_file():
        return None
    with np.load(cell.gt_maps, allow_pickle=False) as z:
        c = z["contact"].astype(np.float32)
    if c.ndim != 2 or c.shape[0] == 0 or c.shape[1] != n:
        return None
    return c


def run_cell(ctx: BenchContext, data: BenchData, cell: Cell) -> dict:
    """Build the cell's data item if needed, run its method, evaluate; the record (a dict)."""
    rec = {"format": RECORD_FORMAT, "key": cell.key, "cell": asdict(cell), "seed": ctx.seed(cell),
           "simulator": ctx.simulator_name, "protocols": list(ctx.profile.protocols)}
    t0 = time.perf_counter()
    try:
        b = data.builder(cell.template_hand)
        task = next((t for t in b.tasks_of(cell.category) if (t.name if t else "any") == cell.task), None)
        item_rec = data.ensure(b, WorkItem(cell.category, task, cell.template_hand))
        reason = None
        if item_rec is None:
            reason = f"data item {cell.category}/{cell.task}/{cell.template_hand} is missing from {data.root}"
        elif "skipped" in item_rec and cell.method != "analytical":
            reason = f"data item skipped: {item_rec['skipped']}"
        elif cell.source == "generated":
            t = next((t for t in item_rec.get("targets", []) if t["object"] == cell.object), None)
            if t is None or "skipped" in t:
                reason = f"target {cell.object}: {t.get('skipped') if t else 'not in the data item'}"
        needs_template = cell.method != "analytical"  # the analytical baseline works on the target alone
        if reason is None and needs_template and not Path(cell.template_grasps).is_file():
            reason = f"no template grasp file {cell.template_grasps}"
        if reason is None and needs_template and item_rec.get("template", {}).get("kept", 1) == 0:
            reason = "the template synthesis kept no grasp"
        if reason is not None:
            rec.update(status="skipped", reason=reason)
            return rec
        out = run_method(ctx, cell)
        rows, sim_s = evaluate_cell(ctx, cell, out.poses)
        rec.update(status="ok", grasps=rows, method_seconds=round(out.seconds, 4),
                   seconds_per_grasp=out.seconds / max(1, len(rows)), simulation_seconds=round(sim_s, 4), info=out.info)
    except Exception as exc:  # one failing cell must not end a long run; the report lists it
        if isinstance(exc, KeyboardInterrupt):
            raise
        rec.update(status="failed", reason=f"{type(exc).__name__}: {exc}", traceback=traceback.format_exc(limit=6))
    finally:
        rec["wall_seconds"] = round(time.perf_counter() - t0, 4)
    return rec
