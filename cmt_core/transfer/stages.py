"""The stages of a transfer, each with one job; :class:`~cmt_core.transfer.TransferPipeline`
composes them.

* load: :class:`ObjectLoader`, object files, meshes, arrays → clouds of N points (cached);
* align: :class:`TargetAligner`, the target moved into the template's frame (cached);
* sample: :func:`template_maps` (the template grasps' maps) and :func:`sample_maps` (the
  model's maps of the target, in batches: every caller of the model samples through it);
* filter: :func:`~cmt_core.recovery.from_maps.build_targets`;
* recover: :func:`recover_grasps`, candidates recovered and the best of each kept;
* score: :func:`~cmt_core.transfer.scoring.score_grasps`;
* simulate: :func:`simulation_mesh` and :func:`simulate_grasps`.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import numpy as np
import torch
from torch import Tensor

from ..errors import CmtError, MeshError
from ..maps import ObjectMaps
from ..objects.cloud import ObjectCloud
from .config import MIN_TARGET_POINTS

#: object clouds from files kept per loader (a template and a few targets)
CLOUD_CACHE = 4


class TransferError(CmtError):
    """The inputs of a transfer cannot be used together."""


# ----------------------------------------------------------------------------- load
class ObjectLoader:
    """Object clouds of exactly N points on ``device``, from a path, a trimesh, an (M, 3) or
    (M, 6) array or a cloud; clouds read from files are kept by (path, mtime, scale, N, seed),
    so repeated runs on one object (several hands, benchmarks) reuse its points and
    signed-distance grid."""

    def __init__(self, device: torch.device):
        self.device = device
        self._clouds: dict[tuple, ObjectCloud] = {}

    def load(self, obj, n: int, *, seed: int = 0, scale: float = 1.0, what: str = "target") -> ObjectCloud:
        """``obj`` as a cloud of ``n`` points, sampled (and resampled) with ``seed``."""
        if isinstance(obj, ObjectCloud):
            cloud = obj
        elif isinstance(obj, (str, os.PathLike)):
            path = Path(obj)
            key = (str(path.resolve()), path.stat().st_mtime_ns if path.exists() else None, float(scale), n, seed)
            if key not in self._clouds:
                if len(self._clouds) >= CLOUD_CACHE:
                    self._clouds.pop(next(iter(self._clouds)))  # the oldest
                self._clouds[key] = self._finish(ObjectCloud.from_file(obj, n, scale=scale, seed=seed), n, seed, what)
            return self._clouds[key]
        elif hasattr(obj, "faces") and hasattr(obj, "vertices"):
            cloud = ObjectCloud.from_mesh(obj, n, scale=scale, seed=seed)
        else:
            arr = np.asarray(obj, dtype=np.float64)
            if arr.ndim != 2 or arr.shape[1] not in (3, 6):
                raise MeshError(f"{what} object: expected a path, a mesh or an (M, 3) array, got shape {arr.shape}")
            check_cloud_size(arr.shape[0], what)
            cloud = ObjectCloud.from_points(arr[:, :3], arr[:, 3:] if arr.shape[1] == 6 else None, n, scale=scale,
                                            seed=seed)
        return self._finish(cloud, n, seed, what)

    def _finish(self, cloud: ObjectCloud, n: int, seed: int, what: str) -> ObjectCloud:
        """Size check, exactly N points (resampled when needed), on the loader's device."""
        if cloud.mesh is None:
            m = cloud.cloud_points.shape[0] if cloud.cloud_points is not None else cloud.num_points
            check_cloud_size(m, what)
        if cloud.num_points != n:
            idx = torch.from_numpy(np.random.default_rng(seed).choice(cloud.num_points, n, replace=cloud.num_points < n))
            cloud = ObjectCloud(cloud.points[idx], cloud.normals[idx], cloud.mesh, cloud.source, cloud.scale,
                                cloud.cloud_points, cloud.cloud_normals)
        return cloud if cloud.points.device == self.device else cloud.to(self.device)


def check_cloud_size(m: int, what: str) -> None:
    if m < MIN_TARGET_POINTS:
        raise MeshError(
            f"the {what} point cloud has {m} points; the transfer needs at least {MIN_TARGET_POINTS} "
            "surface points (a denser scan, or a mesh)"
        )


# ----------------------------------------------------------------------------- align
class TargetAligner:
    """The target moved into the template's frame; moved clouds are kept by (cloud, transform)."""

    def __init__(self):
        self._aligned: dict[tuple, tuple[ObjectCloud, ObjectCloud]] = {}

    def align(self, template: ObjectCloud, target: ObjectCloud, align, *, seed: int = 0):
        """(Alignment, target in the template's frame) for ``align``: "auto" (estimate it, with
        ``seed``), "none" (trust the target's frame), a (4, 4) rigid transform or a file holding one."""
        from ..objects.align import Alignment, check_rigid, estimate_alignment, fit_of, load_alignment_file

        tp = template.points.detach().cpu().numpy()
        ap = target.points.detach().cpu().numpy()
        if isinstance(align, str) and align == "auto":
            alignment = estimate_alignment(tp, ap, seed=seed)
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
                stacklevel=4,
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


# ----------------------------------------------------------------------------- sample
def template_maps(hand, grasps, cloud: ObjectCloud, device) -> ObjectMaps:
    """Maps of every grasp of ``grasps`` (of ``hand``) on ``cloud``: contact (K, N), part
    (K, N), direction (K, N, 3)."""
    from ..maps import maps_from_hand

    poses = grasps.poses(hand)
    if poses.shape[0] == 0:
        raise TransferError(f"{grasps.path or 'the template grasp file'} holds no grasps")
    with torch.no_grad():
        state = hand.forward(poses.to(device))
        maps = maps_from_hand(hand, state, cloud.points, cloud.normals)
    if float(maps.contact.max()) < 0.5:
        warnings.warn(
            "the template grasps barely touch the template object (max contact "
            f"{float(maps.contact.max()):.2f}); is the template object the one the grasps were made on?",
            stacklevel=3,
        )
    return ObjectMaps(maps.contact.float(), maps.part.long(), maps.direction.float())


def sample_maps(model, template_cloud: ObjectCloud, tmaps: ObjectMaps, target: ObjectCloud, task: str,
                indices: Tensor, generator: torch.Generator, config, *, progress: bool = False,
                stop_after: str | None = None) -> ObjectMaps:
    """The target's maps sampled by ``model`` for each row of ``indices`` (the template grasp
    each sample is conditioned on), ``config.batch_size`` at a time, with ``config``'s sampler,
    ``sampler_steps`` and ``eta``. ``stop_after``: the last map to sample (None: all)."""
    text = model.encode_text([task]) if model.config.ablation.use_text else None
    out: list[ObjectMaps] = []
    tp = template_cloud.points.float()
    ap = target.points.float()
    device = model.device
    for start in range(0, indices.numel(), config.batch_size):
        idx = indices[start : start + config.batch_size].to(device)
        b = idx.numel()
        out.append(model.sample(
            tp[None].expand(b, -1, -1), tmaps[idx], ap[None].expand(b, -1, -1), text_embedding=text,
            sampler=config.sampler, steps=config.sampler_steps, eta=config.eta, generator=generator,
            progress=progress, stop_after=stop_after,
        ))
    return ObjectMaps.cat(out)


# ----------------------------------------------------------------------------- recover
def recover_grasps(hand, targets, points: Tensor, normals: Tensor, sdf, recovery_config, grasps: int, samples: int,
                   *, rule: str = "physics", max_penetration_mm: float = 5.0, init_poses: Tensor | None = None):
    """Recover every map sample's candidates (:class:`~cmt_core.recovery.GraspRecovery`) and
    keep the best of each grasp's ``samples × restarts``, judged on the object's ``points`` and
    ``normals`` (N, 3) (:func:`~.selection.select_candidates`). ``init_poses`` (rows, 9 + D):
    given starts for some restarts (:meth:`~cmt_core.recovery.GraspRecovery.recover`)."""
    from ..recovery.recover import GraspRecovery
    from .selection import select_candidates

    rec = GraspRecovery(hand, recovery_config).recover(targets, sdf, init_poses=init_poses)
    return select_candidates(hand, rec, points, normals, sdf, grasps, samples, rule=rule,
                             max_penetration_mm=max_penetration_mm)


# ----------------------------------------------------------------------------- simulate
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


def simulate_grasps(registry, hand, poses: Tensor, mesh, *, simulator: str | None, protocol: str,
                    trials: int | None, workers: int, seed: int, progress: bool = False):
    """(results, simulator name): ``poses`` on ``mesh`` in ``simulator`` (default: the best
    available) with ``protocol``."""
    from ..progress import progress_bar
    from ..sim import parallel

    spec, note = registry.choose_simulator(simulator)
    if note:
        warnings.warn(note, stacklevel=3)
    job = parallel.EvaluationJob(hand=hand.name, simulator=spec.name, protocol=protocol, seed=seed, trials=trials)
    with progress_bar(poses.shape[0], f"simulate {spec.name}/{protocol}", "grasp", enabled=progress) as bar:
        results = parallel.evaluate_parallel(registry, job, poses.detach().cpu(), mesh, workers=workers,
                                             hand=hand if workers <= 1 else None, progress=bar.update)
    return results, spec.name
