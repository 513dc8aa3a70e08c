"""End-to-end transfer: a template grasp of any hand → grasps of any hand on a new object.

::

    from cmt_core.transfer import TransferPipeline, TransferRequest
    pipe = TransferPipeline()                                   # the shipped model, CPU
    result = pipe.run(TransferRequest("mug_shadowhand.json", "new_mug.obj", "hold the mug by its handle",
                                      hand="inspire", num=16))
    result.save("new_mug_inspire.json")                         # grasp file + maps .npz

``pipe.run(template, target, task, hand=..., num=...)`` builds the request from its arguments.
:meth:`TransferPipeline.run` composes the stages of :mod:`cmt_core.transfer.stages`, each
timed in :attr:`~cmt_core.transfer.result.TransferResult.timings` (seconds):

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
   (:class:`~cmt_core.recovery.GraspRecovery`, all grasps in one batch), the best candidate
   of each grasp kept;
5. ``metrics``: :func:`~cmt_core.transfer.scoring.score_grasps` (penetration, contact
   coverage, the canonical parts touching the object, the contact error against the sampled
   map and its contact mass, ``ok``) and what the filter kept of each map;
6. ``simulation`` (optional): the default simulator's lift protocol.
"""

from __future__ import annotations

import time
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path
from typing import Any, Sequence

import torch

from ..errors import UnknownHandError
from ..grasp_file import GraspSet
from ..maps import ObjectMaps
from ..objects.cloud import ObjectCloud
from .config import TransferConfig
from .model_store import load_transfer_model, resolve_device
from .request import DEFAULT_NUM, TransferRequest
from .result import TransferResult
from .scoring import Thresholds, add_simulation, score_grasps
from .stages import (
    CLOUD_CACHE,
    ObjectLoader,
    TargetAligner,
    TransferError,
    recover_grasps,
    sample_maps,
    simulate_grasps,
    simulation_mesh,
    template_maps,
)
from .task_match import TaskMatch, TaskMatcher

#: timed stages of a run; "check" is the simulation check of ``selection="sim"`` (0 otherwise)
STAGES = ("maps", "sampling", "filter", "recovery", "check", "metrics", "simulation")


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
    The pipeline keeps the model, the hands, the object clouds and the aligned targets it
    loads, so repeated runs (several hands, benchmarks) reuse them; ``hands``: a dict of
    loaded hands by name to share with other pipelines.
    """

    def __init__(
        self,
        model=None,
        *,
        checkpoint: str | Path | None = None,
        registry=None,
        device: str | torch.device | None = "cpu",
        config: TransferConfig = TransferConfig(),
        hands: dict[str, Any] | None = None,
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
        self._hands: dict[str, Any] = {} if hands is None else hands
        self._matcher: TaskMatcher | None = None
        self.loader = ObjectLoader(self.device)
        self.aligner = TargetAligner()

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

    @property
    def thresholds(self) -> Thresholds:
        return Thresholds(self.config.max_penetration_mm, self.config.min_contact_parts)

    def check_task(self, task: str) -> TaskMatch | None:
        """Warn (:class:`~cmt_core.transfer.task_match.UnknownTaskWarning`) for a task the model
        was not trained on; ``None`` for a model that ignores the text."""
        if not self.model.config.ablation.use_text:
            return None
        if self._matcher is None:
            self._matcher = TaskMatcher(self.model.text_encoder)
        return self._matcher.check(task)

    # ------------------------------------------------------------------ stages
    def load_object(self, obj, *, scale: float = 1.0, what: str = "target") -> ObjectCloud:
        """An :class:`ObjectCloud` of N points from a path, a trimesh, an (M, 3) array or a cloud."""
        return self.loader.load(obj, self.num_points, seed=self.config.seed, scale=scale, what=what)

    def align_target(self, template: ObjectCloud, target: ObjectCloud, align=None):
        """(Alignment, target in the template's frame) for ``align`` (default ``config.align``):
        "auto", "none", a (4, 4) rigid transform or a file holding one."""
        return self.aligner.align(template, target, self.config.align if align is None else align,
                                  seed=self.config.seed)

    def template_maps(self, grasps: GraspSet, cloud: ObjectCloud) -> ObjectMaps:
        """Maps of every grasp of ``grasps`` on ``cloud``: contact (K, N), part (K, N), direction (K, N, 3)."""
        return template_maps(self.hand(grasps.hand, role="template"), grasps, cloud, self.device)

    def sample_maps(self, template_cloud: ObjectCloud, tmaps: ObjectMaps, target: ObjectCloud, task: str,
                    indices, generator: torch.Generator, progress: bool = False,
                    stop_after: str | None = None) -> ObjectMaps:
        """Target maps for each row of ``indices`` (template grasp per sample), in batches
        (:func:`~cmt_core.transfer.stages.sample_maps` with this pipeline's model and config)."""
        return sample_maps(self.model, template_cloud, tmaps, target, task, indices, generator, self.config,
                           progress=progress, stop_after=stop_after)

    # ------------------------------------------------------------------ end to end
    def run(self, request: TransferRequest | str | Path | GraspSet, target_object=None, task: str | None = None,
            **options) -> TransferResult:
        """The grasps ``request`` asks for (a :class:`TransferRequest`; or its fields:
        ``run(template_grasps, target_object, task, hand=..., num=..., ...)``). Grasps and maps
        are returned in the target's own frame."""
        req = request if isinstance(request, TransferRequest) else TransferRequest(request, target_object, task, **options)
        cfg = self.config
        num = req.check(cfg.num)
        grasps = req.grasp_set()
        template_hand = self.hand(grasps.hand, role="template")
        target_hand = self.hand(req.hand or grasps.hand)
        template_object, template_scale = req.template_source(grasps)
        timings: dict[str, float] = {s: 0.0 for s in STAGES if s != "simulation"}
        match = self.check_task(req.task)

        with _timed(timings, "maps"):
            tcloud = self.load_object(template_object, scale=template_scale, what="template")
            target_own = self.load_object(req.target_object, scale=req.target_scale, what="target")
            alignment, target = self.align_target(tcloud, target_own, req.align)
            tmaps = self.template_maps(grasps, tcloud)
            # the simulated mesh, before any sampling: a point-cloud target is refused here
            sim_mesh = simulation_mesh(target_own, target, alignment) if req.simulate or cfg.selection == "sim" else None
        per = cfg.samples_per_grasp
        # sample j serves returned grasp j // per, conditioned on template grasp (j // per) mod K
        sample_template = (torch.arange(num * per) // per) % tmaps.batch_size
        generator = torch.Generator(device=self.device).manual_seed(cfg.seed)
        with _timed(timings, "sampling"):
            sampled_all = self.sample_maps(tcloud, tmaps, target, req.task, sample_template, generator,
                                           progress=req.progress)
        with _timed(timings, "filter"):
            from ..recovery.from_maps import build_targets

            targets, fres = build_targets(target_hand, target.points, target.normals, sampled_all,
                                          use_filter=cfg.use_filter, filter_config=cfg.filter)
        rcfg = replace(cfg.recovery, progress=req.progress)
        with _timed(timings, "recovery"):  # includes the target's signed-distance grid (cached per cloud)
            sdf = target.sdf("grid", resolution=cfg.sdf_resolution)
            chosen = recover_grasps(target_hand, targets, target.points, target.normals, sdf, rcfg, num, per,
                                    rule=cfg.score_rule, max_penetration_mm=cfg.max_penetration_mm)
        if cfg.selection == "sim":
            from .sim_check import check_by_simulation

            with _timed(timings, "check"):
                chosen = check_by_simulation(self.registry, target_hand, chosen, sim_mesh, cfg.sim_check,
                                             seed=cfg.seed + 1, workers=req.workers, progress=req.progress)
        rows = chosen.sample_rows
        with _timed(timings, "metrics"):
            metrics = score_grasps(target_hand, chosen.poses, target.points, target.normals, sdf,
                                   sampled_all[rows].contact, info=chosen.info, thresholds=self.thresholds)
            self._add_filter_figures(metrics, sampled_all[rows], targets, fres, rows, sample_template[rows])
        sim_results = sim_name = None
        if req.simulate:
            with _timed(timings, "simulation"):
                sim_results, sim_name = simulate_grasps(
                    self.registry, target_hand, chosen.poses, sim_mesh,
                    simulator=req.simulator, protocol=req.protocol, trials=req.trials, workers=req.workers,
                    seed=cfg.seed, progress=req.progress)
            add_simulation(metrics, sim_results, self.thresholds)
        poses, maps_out = _in_target_frame(chosen.poses.detach(), sampled_all[rows].detach().cpu(), alignment)
        return TransferResult(
            hand=target_hand, poses=poses, metrics=metrics, target=target_own, target_maps=maps_out,
            template_cloud=tcloud, template_grasp_maps=tmaps.cpu(), task=req.task, task_match=match,
            template_hand=template_hand.name, template_indices=sample_template[rows].numpy(), timings=timings,
            simulation=sim_results, simulator=sim_name,
            settings=self._settings(rcfg, alignment, chosen.ranking.rule),
            alignment=alignment.to_dict(), ranking=chosen.ranking,
        )

    def _add_filter_figures(self, rows_metrics: list[dict], sampled: ObjectMaps, targets, fres, rows,
                            indices) -> None:
        """What the robust filter kept of each chosen grasp's map, and its template grasp."""
        in_contact = (sampled.contact >= self.config.filter.min_contact).sum(1).cpu()
        reliable = targets.reliable[rows].sum(1).cpu() if targets.reliable is not None else in_contact
        valid = fres.part_valid[rows] if fres is not None else None
        for i, row in enumerate(rows_metrics):
            row["template_grasp"] = int(indices[i])
            row["contact_points"] = int(in_contact[i])
            row["reliable_points"] = int(reliable[i])
            row["reliable_fraction"] = float(reliable[i]) / max(1, int(in_contact[i]))
            if valid is not None:
                row["valid_parts"] = int(valid[i].sum())

    def _settings(self, rcfg, alignment, rule_applied: str) -> dict:
        """The settings a transfer ran with, for the grasp file."""
        cfg = self.config
        return {
            "sampler": cfg.sampler,
            "sampler_steps": cfg.sampler_steps,
            "num_points": self.num_points,
            "robust_filter": cfg.use_filter,
            "recovery_steps": rcfg.steps,
            "recovery_restarts": rcfg.restarts,
            "recovery_energy": rcfg.energy,
            "recovery_pair_candidates": rcfg.pair_candidates,
            "samples_per_grasp": cfg.samples_per_grasp,
            "candidates_per_grasp": cfg.candidates_per_grasp,
            "selection": cfg.selection,
            # the rule that ranked (``learned`` reads ``physics`` for a hand without a model)
            "selection_rule": rule_applied,
            **({"sim_check": cfg.sim_check.to_dict()} if cfg.selection == "sim" else {}),
            "seed": cfg.seed,
            "checkpoint": str(self.checkpoint_path) if self.checkpoint_path else None,
            "alignment": alignment.to_dict(),
        }


def _in_target_frame(poses, maps: ObjectMaps, alignment) -> tuple[torch.Tensor, ObjectMaps]:
    """Poses and maps from the template's frame back into the target's own: the poses, and
    the direction vectors of the maps."""
    if alignment.is_identity:
        return poses, maps
    from ..objects.align import transform_poses

    poses = transform_poses(poses, alignment.inverse)
    if maps.direction is not None:
        d = maps.direction.numpy()
        maps = maps.with_maps(direction=torch.from_numpy((d @ alignment.matrix[:3, :3]).astype(d.dtype)))
    return poses, maps


def transfer(template_grasps, target_object, task: str, *, hand: str | None = None, num: int = DEFAULT_NUM,
             checkpoint: str | Path | None = None, device: str = "cpu", **kwargs) -> TransferResult:
    """One-call form of :meth:`TransferPipeline.run` with the shipped (or named) model."""
    pipe = TransferPipeline(checkpoint=checkpoint, device=device)
    return pipe.run(TransferRequest(template_grasps, target_object, task, hand=hand, num=num, **kwargs))


__all__: Sequence[str] = ("CLOUD_CACHE", "TransferPipeline", "TransferRequest", "TransferResult", "TransferError",
                          "transfer", "STAGES")
