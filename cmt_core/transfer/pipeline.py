"""End-to-end transfer: a template grasp of any hand → grasps of any hand on a new object.

::

    from cmt_core.transfer import TransferPipeline
    pipe = TransferPipeline()                                   # the shipped model, CPU
    result = pipe.run("mug_shadowhand.json", "new_mug.obj", "hold the mug by its handle",
                      hand="inspire", num=16)
    result.save("new_mug_inspire.json")                         # grasp file + maps .npz

Stages, each timed in :attr:`~cmt_core.transfer.result.TransferResult.timings` (seconds):

0. (inside ``maps``) the target is aligned to the template's frame
   (:func:`~cmt_core.objects.align.estimate_alignment`, or a given 4x4 transform); every
   later stage runs in the template's frame, and the grasps and maps come back in the
   target's own frame (:attr:`TransferResult.alignment` records the transform and its fit);

1. ``maps``: contact, part and direction maps of the template grasps on the template's
   N points (:func:`~cmt_core.maps.maps_from_hand`), for the template's own hand;
2. ``sampling``: the cascaded diffusion model samples the target's maps, sample ``i``
   conditioned on template grasp ``i mod K`` and the task text (DDIM-50 by default);
3. ``filter``: the robust filter keeps the points whose directions agree on a centre
   per part (:func:`~cmt_core.robust_filter.robust_filter`), in the target hand's parts;
4. ``recovery``: the target hand's pose is optimised against the filtered maps
   (:class:`~cmt_core.recovery.GraspRecovery`, all grasps in one batch);
5. ``metrics``: penetration, contact coverage, the canonical parts touching the object,
   the contact error between the recovered grasp's contact map and the sampled one, and the
   sampled map's contact mass (its mean over the N points: 0 for a map that touches
   nothing, whose contact error is then small for a hand that touches nothing either);
   ``ok`` (:func:`~cmt_core.metrics.grasp_ok`): penetration ≤ 5 mm and contact (two parts
   within 2 mm, or the simulator's success where one ran);
6. ``simulation`` (optional): the default simulator's lift protocol.
"""

from __future__ import annotations

import math
import os
import time
import warnings
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import torch
from torch import Tensor

from ..errors import CmtError, MeshError, UnknownHandError
from ..grasp_file import GraspSet, load_grasp_file
from ..maps import ObjectMaps
from ..metrics import grasp_ok
from ..objects.cloud import ObjectCloud
from .config import MIN_TARGET_POINTS, TransferConfig
from .model_store import load_transfer_model, resolve_device
from .selection import select_candidates
from .result import TransferResult
from .task_match import TaskMatch, TaskMatcher

#: object clouds from files kept per pipeline (a template and a few targets)
CLOUD_CACHE = 4
STAGES = ("maps", "sampling", "filter", "recovery", "metrics", "simulation")


class TransferError(CmtError):
    """The inputs of a transfer cannot be used together."""


@contextmanager
def _timed(timings: dict, stage: str):
    t0 = time.perf_counter()
    try:
        yield
    finally:
        timings[stage] = timings.get(stage, 0.0) + time.perf_counter() - t0


class TransferPipeline:
    """Template grasp + target object + task → grasps of any registered hand.

    ``model``: a :class:`~cmt_core.diffusion.CascadedTransferModel`; default: the one in
    ``checkpoint`` (default: ``$CMT_CHECKPOINT``, else the shipped checkpoint), loaded on
    first use. ``device``: "cpu", "cuda[:N]" or "auto"; an unavailable one is refused.
    """

    def __init__(
        self,
        model=None,
        *,
        checkpoint: str | Path | None = None,
        registry=None,
        device: str | torch.device | None = "cpu",
        config: TransferConfig = TransferConfig(),
    ):
        self.device = resolve_device(device)
        self._model = model.to(self.device).eval() if model is not None else None
        self._checkpoint = checkpoint
        self.checkpoint_path: Path | None = None
        self.config = config
        if registry is None:
            from ..plugins import build_registry

            registry = build_registry()
        self.registry = registry
        self._hands: dict[str, Any] = {}
        self._matcher: TaskMatcher | None = None
        #: clouds loaded from files, by (path, mtime, scale, N, seed): repeated runs on one
        #: object (several hands, benchmarks) reuse its points and signed-distance grid
        self._clouds: dict[tuple, ObjectCloud] = {}
        #: targets moved into a template's frame, by (id of the cloud, transform bytes)
        self._aligned: dict[tuple, tuple[ObjectCloud, ObjectCloud]] = {}

    # ------------------------------------------------------------------ resources
    @property
    def model(self):
        if self._model is None:
            ckpt = load_transfer_model(self._checkpoint, device=self.device)
            self._model = ckpt.model
            self.checkpoint_path = ckpt.path
        return self._model

    def hand(self, name: str, *, role: str = "target"):
        """The registered hand ``name`` (cached); an unknown one lists the registered hands."""
        if name not in self._hands:
            try:
                self._hands[name] = self.registry.load_hand(name, device=str(self.device))
            except UnknownHandError as exc:
                if role == "template":
                    raise TransferError(
                        f"the template grasps are for hand {name!r}, which is not installed; registered hands: "
                        f"{', '.join(exc.registered) or '(none)'}. Install its plugin (see `cmt hands`)"
                    ) from exc
                raise
        return self._hands[name]

    @property
    def num_points(self) -> int:
        return int(self.config.num_points or self.model.config.num_points)

    def load_object(self, obj, *, scale: float = 1.0, what: str = "target") -> ObjectCloud:
        """An :class:`ObjectCloud` of N points from a path, a trimesh, an (M, 3) array or a cloud."""
        n = self.num_points
        seed = self.config.seed
        if isinstance(obj, ObjectCloud):
            cloud = obj
        elif isinstance(obj, (str, os.PathLike)):
            path = Path(obj)
            key = (str(path.resolve()), path.stat().st_mtime_ns if path.exists() else None, float(scale), n, seed)
            if key not in self._clouds:
                if len(self._clouds) >= CLOUD_CACHE:
                    self._clouds.pop(next(iter(self._clouds)))  # the oldest
                self._clouds[key] = self._finish_cloud(ObjectCloud.from_file(obj, n, scale=scale, seed=seed), what)
            return self._clouds[key]
        elif hasattr(obj, "faces") and hasattr(obj, "vertices"):
            cloud = ObjectCloud.from_mesh(obj, n, scale=scale, seed=seed)
        else:
            arr = np.asarray(obj, dtype=np.float64)
            if arr.ndim != 2 or arr.shape[1] not in (3, 6):
                raise MeshError(f"{what} object: expected a path, a mesh or an (M, 3) array, got shape {arr.shape}")
            self._check_cloud_size(arr.shape[0], what)
            cloud = ObjectCloud.from_points(arr[:, :3], arr[:, 3:] if arr.shape[1] == 6 else None, n, scale=scale, seed=seed)
        return self._finish_cloud(cloud, what)

    def _finish_cloud(self, cloud: ObjectCloud, what: str) -> ObjectCloud:
        """Size check, exactly N points (resampled when needed), on the pipeline's device."""
        n, seed = self.num_points, self.config.seed
        if cloud.mesh is None:
            m = cloud.cloud_points.shape[0] if cloud.cloud_points is not None else cloud.num_points
            self._check_cloud_size(m, what)
        if cloud.num_points != n:
            idx = torch.from_numpy(np.random.default_rng(seed).choice(cloud.num_points, n, replace=cloud.num_points < n))
            cloud = ObjectCloud(cloud.points[idx], cloud.normals[idx], cloud.mesh, cloud.source, cloud.scale,
                                cloud.cloud_points, cloud.cloud_normals)
        return cloud if cloud.points.device == self.device else cloud.to(self.device)

    @staticmethod
    def _check_cloud_size(m: int, what: str) -> None:
        if m < MIN_TARGET_POINTS:
            raise MeshError(
                f"the {what} point cloud has {m} points; the transfer needs at least {MIN_TARGET_POINTS} "
                "surface points (a denser scan, or a mesh)"
            )

    def check_task(self, task: str) -> TaskMatch | None:
        """Warn (:class:`~cmt_core.transfer.task_match.UnknownTaskWarning`) for a task the model
        was not trained on; ``None`` for a model that ignores the text."""
        if not self.model.config.ablation.use_text:
            return None
        if self._matcher is None:
            self._matcher = TaskMatcher(self.model.text_encoder)
        return self._matcher.check(task)

    # ------------------------------------------------------------------ stages
    def align_target(self, template: ObjectCloud, target: ObjectCloud, align=None):
        """(Alignment, target in the template's frame) for ``align``: "auto" (estimate it),
        "none" (trust the target's frame), a (4, 4) rigid transform or a file holding one."""
        from ..objects.align import Alignment, check_rigid, estimate_alignment, fit_of, load_alignment_file

        align = self.config.align if align is None else align
        tp = template.points.detach().cpu().numpy()
        ap = target.points.detach().cpu().numpy()
        if isinstance(align, str) and align == "auto":
            alignment = estimate_alignment(tp, ap, seed=self.config.seed)
        elif isinstance(align, str) and align == "none":
            alignment = Alignment(np.eye(4), 0.0, 0.0, "none")
        elif isinstance(align, (str, os.PathLike)):
            alignment = fit_of(tp, ap, load_alignment_file(align), "given")
        else:
            alignment = fit_of(tp, ap, check_rigid(align), "given")
        if alignment.poor and alignment.method != "none":
            warnings.warn(
                f"the target fits the template's shape poorly after alignment (chamfer RMS "
                f"{alignment.residual_m * 1000:.1f} mm, {alignment.relative_residual:.2f} of the template's radius): "
                "the objects may differ too much for a reliable frame; check the result, or give the transform "
                "(--align FILE)",
                stacklevel=3,
            )
        if alignment.is_identity:
            return alignment, target
        key = (id(target), alignment.matrix.tobytes())
        hit = self._aligned.get(key)
        if hit is None or hit[0] is not target:
            if len(self._aligned) >= CLOUD_CACHE:
                self._aligned.pop(next(iter(self._aligned)))
            hit = (target, target.transformed(alignment.matrix))
            self._aligned[key] = hit
        return alignment, hit[1]

    def template_maps(self, grasps: GraspSet, cloud: ObjectCloud) -> ObjectMaps:
        """Maps of every grasp of ``grasps`` on ``cloud``: contact (K, N), part (K, N), direction (K, N, 3)."""
        from ..maps import maps_from_hand

        hand = self.hand(grasps.hand, role="template")
        poses = grasps.poses(hand)
        if poses.shape[0] == 0:
            raise TransferError(f"{grasps.path or 'the template grasp file'} holds no grasps")
        with torch.no_grad():
            state = hand.forward(poses.to(self.device))
            maps = maps_from_hand(hand, state, cloud.points, cloud.normals)
        if float(maps.contact.max()) < 0.5:
            warnings.warn(
                "the template grasps barely touch the template object (max contact "
                f"{float(maps.contact.max()):.2f}); is the template object the one the grasps were made on?",
                stacklevel=2,
            )
        return ObjectMaps(maps.contact.float(), maps.part.long(), maps.direction.float())

    def sample_maps(self, template_cloud: ObjectCloud, tmaps: ObjectMaps, target: ObjectCloud, task: str,
                    indices: Tensor, generator: torch.Generator, progress: bool = False) -> ObjectMaps:
        """Target maps for each row of ``indices`` (template grasp per sample), in batches.

        tmaps: the template's maps (:meth:`template_maps`).
        """
        cfg = self.config
        model = self.model
        text = model.encode_text([task]) if model.config.ablation.use_text else None
        out: list[ObjectMaps] = []
        tp = template_cloud.points.float()
        ap = target.points.float()
        for start in range(0, indices.numel(), cfg.batch_size):
            idx = indices[start : start + cfg.batch_size].to(self.device)
            b = idx.numel()
            out.append(model.sample(
                tp[None].expand(b, -1, -1), tmaps[idx], ap[None].expand(b, -1, -1), text_embedding=text,
                sampler=cfg.sampler, steps=cfg.steps, eta=cfg.eta, generator=generator, progress=progress,
            ))
        return ObjectMaps.cat(out)

    # ------------------------------------------------------------------ end to end
    def run(
        self,
        template_grasps: str | Path | GraspSet,
        target_object,
        task: str,
        *,
        hand: str | None = None,
        template_object=None,
        num: int | None = None,
        target_scale: float = 1.0,
        template_scale: float | None = None,
        simulate: bool = False,
        simulator: str | None = None,
        protocol: str = "lift",
        trials: int | None = None,
        workers: int = 1,
        progress: bool = False,
        align=None,
    ) -> TransferResult:
        """Transfer ``template_grasps`` (a grasp file of any registered hand) onto
        ``target_object`` (mesh or point cloud path, trimesh, (M, 3) array or ObjectCloud)
        for ``task``, as ``num`` grasps of ``hand`` (default: the template's hand).

        ``template_object``: the template's object (default: the mesh the grasp file names).
        ``simulate``: also run ``simulator`` (default: the best available) with ``protocol``.
        ``align``: the target's frame alignment (default ``config.align``): "auto", "none",
        a (4, 4) rigid transform from the target's frame to the template's, or a file holding
        one. Grasps and maps are returned in the target's own frame.
        """
        from ..recovery.from_maps import build_targets
        from ..recovery.recover import GraspRecovery

        cfg = self.config
        num = int(num or cfg.num)
        if num < 1:
            raise TransferError(f"num must be at least 1, got {num}")
        if not isinstance(task, str) or not task.strip():
            raise TransferError("the task text is empty; describe the task, e.g. 'hold the mug by its handle'")
        grasps = template_grasps if isinstance(template_grasps, GraspSet) else load_grasp_file(template_grasps)
        template_hand = self.hand(grasps.hand, role="template")
        target_hand = self.hand(hand or grasps.hand)
        if template_object is None:
            template_object = grasps.object_path()
            if template_object is None:
                raise TransferError(
                    f"{grasps.path or 'the template grasp file'} names no object mesh; pass the template object"
                )
            if template_scale is None:
                template_scale = grasps.object_scale
        timings: dict[str, float] = {s: 0.0 for s in STAGES if s != "simulation"}
        match = self.check_task(task)

        with _timed(timings, "maps"):
            tcloud = self.load_object(template_object, scale=template_scale or 1.0, what="template")
            target_own = self.load_object(target_object, scale=target_scale, what="target")
            alignment, target = self.align_target(tcloud, target_own, align)
            tmaps = self.template_maps(grasps, tcloud)
        k = tmaps.batch_size
        per = cfg.samples_per_grasp
        # sample j serves returned grasp j // per, conditioned on template grasp (j // per) mod K
        sample_template = (torch.arange(num * per) // per) % k
        generator = torch.Generator(device=self.device).manual_seed(cfg.seed)
        with _timed(timings, "sampling"):
            sampled_all = self.sample_maps(tcloud, tmaps, target, task, sample_template, generator, progress=progress)

        with _timed(timings, "filter"):
            targets, fres = build_targets(
                target_hand, target.points, target.normals, sampled_all, use_filter=cfg.use_filter,
                filter_config=cfg.filter,
            )
        rcfg = replace(cfg.recovery, progress=progress)
        with _timed(timings, "recovery"):  # includes the target's signed-distance grid (cached per cloud)
            sdf = target.sdf("grid", resolution=cfg.sdf_resolution)
            rec = GraspRecovery(target_hand, rcfg).recover(targets, sdf)
            chosen = select_candidates(target_hand, rec, target.points, target.normals, sdf, num, per,
                                       rule=cfg.selection, max_penetration_mm=cfg.max_penetration_mm)
        rows = chosen.sample_rows
        indices = sample_template[rows]
        sampled = sampled_all[rows]

        with _timed(timings, "metrics"):
            metrics = self._metrics(target_hand, chosen, target, sdf, sampled, targets, fres, rows, indices)

        sim_results = None
        sim_name = None
        if simulate:
            sim_results, sim_name = self._simulate(target_hand, chosen.poses, simulation_mesh(target_own, target, alignment),
                                                   simulator, protocol, trials,
                                                   workers, timings, progress)
            for m, r in zip(metrics, sim_results):
                m["sim_success"] = bool(r.success)
                m["sim_trial_rate"] = float(r.success_rate)
                m["ok"] = grasp_ok(m.get("max_penetration_mm", math.inf), m.get("contact_parts"), m["sim_success"],
                                   max_penetration_mm=cfg.max_penetration_mm, min_contact_parts=cfg.min_contact_parts)

        settings = {
            "sampler": cfg.sampler,
            "sampler_steps": cfg.steps,
            "num_points": self.num_points,
            "robust_filter": cfg.use_filter,
            "recovery_steps": rcfg.steps,
            "recovery_restarts": rcfg.restarts,
            "recovery_energy": rcfg.energy,
            "samples_per_grasp": per,
            "candidates_per_grasp": per * rcfg.restarts,
            "selection": cfg.selection,
            "seed": cfg.seed,
            "checkpoint": str(self.checkpoint_path) if self.checkpoint_path else None,
            "alignment": alignment.to_dict(),
        }
        # back into the target's own frame: the poses, and the direction vectors of the maps
        poses = chosen.poses.detach()
        maps_out = sampled.detach().cpu()
        if not alignment.is_identity:
            from ..objects.align import transform_poses

            poses = transform_poses(poses, alignment.inverse)
            if maps_out.direction is not None:
                d = maps_out.direction.numpy()
                maps_out = maps_out.with_maps(direction=torch.from_numpy((d @ alignment.matrix[:3, :3]).astype(d.dtype)))
        return TransferResult(
            hand=target_hand,
            poses=poses,
            metrics=metrics,
            target=target_own,
            target_maps=maps_out,
            template_cloud=tcloud,
            template_grasp_maps=tmaps.cpu(),
            task=task,
            task_match=match,
            template_hand=template_hand.name,
            template_indices=indices.numpy(),
            timings=timings,
            simulation=sim_results,
            simulator=sim_name,
            settings=settings,
            alignment=alignment.to_dict(),
        )

    def _metrics(self, hand, chosen, target: ObjectCloud, sdf, sampled, targets, fres, rows, indices) -> list[dict]:
        """Metrics of the chosen grasps; ``sampled`` holds their own map samples, ``targets``
        and ``fres`` every sample's (``rows`` picks the chosen ones)."""
        from ..maps import maps_from_hand
        from ..metrics import evaluate_grasps

        cfg = self.config
        mass = sampled.contact.float().mean(1).cpu()
        with torch.no_grad():
            state = hand.forward(chosen.poses)
            got = maps_from_hand(hand, state, target.points, target.normals)
            ref = sampled.contact.to(got.contact)
            gm = evaluate_grasps(hand, state, target.points, sdf, contact=got.contact, reference_contact=ref)
        rows_metrics = gm.to_dicts()
        in_contact = (sampled.contact >= cfg.filter.min_contact).sum(1).cpu()
        reliable = targets.reliable[rows].sum(1).cpu() if targets.reliable is not None else in_contact
        valid = fres.part_valid[rows] if fres is not None else None
        for i, row in enumerate(rows_metrics):
            row.update(chosen.info[i])
            row["template_grasp"] = int(indices[i])
            row["contact_points"] = int(in_contact[i])
            row["reliable_points"] = int(reliable[i])
            row["reliable_fraction"] = float(reliable[i]) / max(1, int(in_contact[i]))
            if valid is not None:
                row["valid_parts"] = int(valid[i].sum())
            row["contact_mass"] = float(mass[i])
            row["ok"] = grasp_ok(row.get("max_penetration_mm", math.inf), row.get("contact_parts"),
                                 max_penetration_mm=cfg.max_penetration_mm, min_contact_parts=cfg.min_contact_parts)
        return rows_metrics

    def _simulate(self, hand, poses, mesh, simulator, protocol, trials, workers, timings,
                  progress: bool = False):
        from ..progress import progress_bar
        from ..sim.parallel import EvaluationJob, evaluate_parallel

        spec, note = self.registry.choose_simulator(simulator)
        if note:
            warnings.warn(note, stacklevel=3)
        job = EvaluationJob(hand=hand.name, simulator=spec.name, protocol=protocol, seed=self.config.seed, trials=trials)
        with _timed(timings, "simulation"):
            with progress_bar(poses.shape[0], f"simulate {spec.name}/{protocol}", "grasp", enabled=progress) as bar:
                results = evaluate_parallel(self.registry, job, poses.detach().cpu(), mesh, workers=workers,
                                            hand=hand if workers <= 1 else None, progress=bar.update)
        return results, spec.name


def simulation_mesh(target_own: ObjectCloud, target: ObjectCloud, alignment):
    """The mesh the simulator grasps, in the template's frame (``target``'s): a target OBJ made
    of convex bodies brings its pieces along (:func:`~cmt_core.sim.object_mesh.load_mesh_with_pieces`,
    moved by the alignment), so the physics uses them as the user gave them."""
    if target.mesh is None:
        raise TransferError(
            "simulation needs the target's mesh, and the target is a point cloud; run without --simulate "
            "or pass a mesh"
        )
    source = target_own.source
    if source is None or Path(source).suffix.lower() != ".obj" or not Path(source).is_file():
        return target.mesh
    from ..sim.object_geometry import PIECES_KEY
    from ..sim.object_mesh import has_pieces, load_mesh_with_pieces, transformed_mesh

    given = load_mesh_with_pieces(source, float(target_own.scale))
    if not has_pieces(given):
        return target.mesh
    if not alignment.is_identity:
        given = transformed_mesh(given, alignment.matrix)
    mesh = target.mesh.copy()
    mesh.metadata[PIECES_KEY] = given.metadata[PIECES_KEY]
    return mesh


def transfer(template_grasps, target_object, task: str, *, hand: str | None = None, num: int = 8,
             checkpoint: str | Path | None = None, device: str = "cpu", **kwargs) -> TransferResult:
    """One-call form of :meth:`TransferPipeline.run` with the shipped (or named) model."""
    pipe = TransferPipeline(checkpoint=checkpoint, device=device, config=TransferConfig(num=num))
    return pipe.run(template_grasps, target_object, task, hand=hand, num=num, **kwargs)


__all__: Sequence[str] = ("TransferPipeline", "TransferResult", "TransferError", "transfer", "STAGES")
