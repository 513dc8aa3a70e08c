"""GraspSynthesis: analytical grasps of any hand on one object, optionally for a task.

>>> synth = GraspSynthesis(hand, ObjectCloud.from_file("mug.obj"), region, simulator=sim)  # doctest: +SKIP
>>> result = synth.run(8, seed=0)                                                           # doctest: +SKIP
>>> result.poses.shape, result.yield_                                                       # doctest: +SKIP

The optimiser (documented choice): **Adam on the pose** (translation, 6D rotation, joints;
cosine-decayed steps, joints projected into their limits) **plus Metropolis–Hastings
re-selection of the contact points** at every step with an annealed temperature
(:class:`~cmt_core.synthesis.config.AnnealingConfig`). DexGraspNet instead takes
RMSProp-scaled gradient steps and accepts pose *and* contact proposals jointly by Metropolis
over ~6000 steps; Adam reaches comparable energies in a few hundred steps, which is what a
CPU affords. The contact proposal is scored at the same pose as the current choice, so it
costs one distance query of n points per grasp and no extra forward pass.

After the annealed run the pose settles for ``settle_steps`` (half step sizes, no switches)
on the contacts it can reach: per touching part, the candidate nearest the object. Contacts
drawn at random seldom switch in a few hundred steps, and a phalanx that meets a convex
object along one line (the flat links of a Barrett hand) cannot bring most of its points to
the surface; without this the contact-distance filter rejected most grasps of such hands.

A round optimises ``restarts`` grasps; each is one *attempt*. After optimisation a grasp
must pass cheap exact filters (:class:`~cmt_core.synthesis.config.AcceptanceConfig`:
penetration, contact distance, self-penetration, task compliance of its contact map) and
then the simulator. Rounds repeat until enough grasps are accepted or ``max_rounds`` ran.
The yield is accepted / attempted.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import torch
from torch import Tensor

from ..hands.model import HandModel
from ..maps.contact import aligned_distance, contact_from_distance
from .config import SynthesisConfig
from .contacts import contact_candidates, initial_contacts, propose_switch
from .energy import SynthesisEnergy, median_spacing
from .errors import SynthesisError
from .init import initial_poses
from .region import TaskRegion
from .self_collision import self_collision_for

MM = 1000.0
COMPLIANCE_RADIUS = 0.025  #: m, region samples farther from the hand have contact < 0.002
REFRESH_EVERY = 8  #: steps between re-selections of the penetration terms' active pairs


@dataclass
class SynthesisResult:
    """Accepted grasps (best energy first) and the bookkeeping of the attempts."""

    hand: str
    poses: Tensor  #: (K, 9 + D) accepted grasps, object frame
    metrics: list[dict]  #: K dicts: energy terms, penetration_mm, sim_success, ...
    attempted: int = 0  #: grasps optimised
    passed_filters: int = 0  #: passed the geometric filters
    accepted: int = 0  #: passed filters and the simulator (all of them, before truncation to K)
    rejected: dict[str, int] = field(default_factory=dict)  #: first failed filter → count
    simulator: str | None = None
    rounds: int = 0

    @property
    def yield_(self) -> float:
        """accepted / attempted (0 when nothing was attempted)."""
        return self.accepted / self.attempted if self.attempted else 0.0

    def summary(self) -> dict:
        return {
            "attempted": self.attempted,
            "passed_filters": self.passed_filters,
            "accepted": self.accepted,
            "yield": round(self.yield_, 4),
            "rejected": dict(sorted(self.rejected.items())),
            "simulator": self.simulator,
            "rounds": self.rounds,
            "kept": int(self.poses.shape[0]),
        }

    def to_grasp_set(self, hand: HandModel, *, object_mesh: str | None = None, task: str | None = None):
        """A :class:`~cmt_core.grasp_file.GraspSet` with the metrics and a ``synthesis`` summary."""
        from ..grasp_file import GraspSet

        gs = GraspSet.from_poses(hand, self.poses, object_mesh=object_mesh, task=task, metrics=self.metrics)
        gs.extra["synthesis"] = self.summary()
        return gs


def _round_float(x: float, digits: int = 6) -> float:
    x = float(x)
    return round(x, digits) if math.isfinite(x) else x


class _Adam:
    """Adam (Kingma & Ba) on a few tensors with one step size each, scaled per step.

    Written out (a dozen lines) rather than ``torch.optim.Adam``, whose construction imports
    ``torch._dynamo``, a start-up cost paid by every process.
    """

    def __init__(self, params: list[Tensor], lrs: list[float], betas=(0.9, 0.999), eps: float = 1e-8):
        self.params, self.lrs, self.betas, self.eps = params, lrs, betas, eps
        self.m = [torch.zeros_like(p) for p in params]
        self.v = [torch.zeros_like(p) for p in params]
        self.t = 0

    def zero_grad(self) -> None:
        for p in self.params:
            p.grad = None

    @torch.no_grad()
    def step(self, scale: float = 1.0) -> None:
        self.t += 1
        b1, b2 = self.betas
        for p, lr, m, v in zip(self.params, self.lrs, self.m, self.v):
            if p.grad is None:
                continue
            g = torch.nan_to_num(p.grad, nan=0.0, posinf=0.0, neginf=0.0)
            m.mul_(b1).add_(g, alpha=1 - b1)
            v.mul_(b2).addcmul_(g, g, value=1 - b2)
            mhat = m / (1 - b1**self.t)
            vhat = v / (1 - b2**self.t)
            p.sub_(lr * scale * mhat / (vhat.sqrt() + self.eps))


class GraspSynthesis:
    """Synthesise grasps of ``hand`` on ``obj`` (an :class:`~cmt_core.objects.cloud.ObjectCloud`).

    ``region``: a :class:`TaskRegion` (None: task-free, the whole surface).
    ``simulator``: a loaded simulator (``registry.load_simulator()``) or None to keep every
    grasp that passes the filters (``sim_success`` is then absent from the metrics).
    """

    def __init__(self, hand: HandModel, obj, region: TaskRegion | None = None, config: SynthesisConfig = SynthesisConfig(), simulator=None):
        self.hand = hand
        self.obj = obj
        self.config = cfg = config
        self.simulator = simulator
        kw = dict(device=hand.device, dtype=hand.dtype)
        self.exact_sdf = obj.sdf()
        self.pen_sdf = obj.sdf("grid", resolution=cfg.grid_resolution) if cfg.penetration_sdf == "grid" else self.exact_sdf
        if region is None:
            g = torch.Generator().manual_seed(0)
            idx = torch.randperm(obj.num_points, generator=g)[: cfg.region_points]
            region = TaskRegion.everywhere(obj.points[idx].numpy(), obj.normals[idx].numpy())
        # outward normals from the object's own (oriented) surface, whatever the labels' source
        with torch.no_grad():
            q = self.exact_sdf.query(region.points.to(obj.points))
        region = TaskRegion(region.points, q.normal.detach().cpu().to(torch.float32), region.labels, region.part_names,
                            region.allowed_parts, region.allowed, region.approach)
        self.region = region
        self.region_spacing = median_spacing(region.points)
        self.candidates = contact_candidates(hand, cfg.contact_region, minimum=cfg.contacts)
        gen = torch.Generator().manual_seed(0)
        n_obj = min(cfg.object_points, obj.num_points)
        pick = torch.randperm(obj.num_points, generator=gen)[:n_obj]
        self.object_points = obj.points[pick].to(**kw)
        self.object_normals = obj.normals[pick].to(**kw)
        from ..hands.primitives import farthest_point_indices

        with torch.no_grad():
            open_pts = hand.forward(hand.make_pose(batch_size=1)).surface_points[0].double().cpu().numpy()
        self.hand_points = torch.as_tensor(
            farthest_point_indices(open_pts, min(cfg.hand_points, hand.num_surface_points), seed=0), device=hand.device
        )
        self.self_collision = self_collision_for(hand, cfg.self_points, cfg.self_adjacency_gap)
        self.energy = SynthesisEnergy(
            hand, self.exact_sdf, self.pen_sdf, self.object_points, self.object_normals, region, self.candidates, self.hand_points,
            cfg.weights, self.self_collision, cfg.avoid_distance,
        )
        self._check_reachable()

    # ------------------------------------------------------------------ checks
    def _check_reachable(self) -> None:
        """Refuse tasks no hand point can satisfy: an empty region, or allowed parts that lie
        everywhere closer than ``avoid_distance / 4`` to the disallowed ones (a contact there
        always touches the rest too)."""
        reg = self.region
        if not bool(reg.allowed.any()):
            raise SynthesisError("the task region is empty: no object surface is on the task's parts")
        dis = reg.disallowed_points
        if reg.task_free or dis.shape[0] == 0:
            return
        from scipy.spatial import cKDTree

        d, _ = cKDTree(dis.double().numpy()).query(reg.allowed_points.double().numpy(), k=1)
        margin = 0.25 * self.config.avoid_distance
        if float(np.max(d)) < margin:
            raise SynthesisError(
                f"no point of the task's parts {list(reg.allowed_parts)} lies farther than {margin * 1000:.1f} mm "
                f"from the other parts: hand {self.hand.name!r} cannot touch them without touching the rest. "
                "Choose another task or label a larger region."
            )

    # ------------------------------------------------------------------ optimisation
    def initial_poses(self, batch: int, generator: torch.Generator) -> Tensor:
        cfg = self.config
        return initial_poses(
            self.hand, self.region, self.pen_sdf, batch,
            approach_noise=cfg.init_approach_noise, joint_close=cfg.init_joint_close,
            clearance=cfg.init_clearance, test_points=self.hand_points, generator=generator,
        )

    def nearest_contacts(self, poses: Tensor) -> Tensor:
        """(B, n) contacts for given poses: per distinct part, the candidate closest to the object."""
        hand, n = self.hand, self.config.contacts
        with torch.no_grad():
            state = hand.forward(poses)
            pts = state.surface_points[:, self.candidates]
            d = self.pen_sdf(pts).abs()  # (B, C)
        parts = hand.surface_parts[self.candidates]
        uniq = torch.unique(parts)
        per_part = torch.stack([torch.where(parts[None] == p, d, torch.full_like(d, float("inf"))).min(-1) .values for p in uniq], -1)
        arg = torch.stack([torch.where(parts[None] == p, d, torch.full_like(d, float("inf"))).argmin(-1) for p in uniq], -1)
        order = per_part.argsort(-1)
        k = min(n, len(uniq))
        chosen = torch.gather(arg, 1, order[:, :k])
        if k < n:  # fewer parts than contacts: repeat the closest parts' second-best points
            extra = d.argsort(-1)[:, : n - k]
            chosen = torch.cat([chosen, extra], -1)
        return chosen

    def optimise(self, poses: Tensor, contacts: Tensor, steps: int, generator: torch.Generator, desc: str = "synthesis",
                 lr_scale: float = 1.0, switch: bool = True) -> tuple[Tensor, Tensor]:
        """Run the annealed optimisation from (B, 9 + D) poses and (B, n) contacts.

        ``lr_scale`` scales every step size (refinement starts near a grasp); ``switch=False``
        keeps the contacts fixed."""
        cfg, hand, energy = self.config, self.hand, self.energy
        trans = poses[:, 0:3].detach().clone().requires_grad_(True)
        rot = poses[:, 3:9].detach().clone().requires_grad_(True)
        joints = poses[:, 9:].detach().clone().requires_grad_(True)
        opt = _Adam([trans, rot, joints], [lr_scale * cfg.lr_translation, lr_scale * cfg.lr_rotation, lr_scale * cfg.lr_joints])
        ann = cfg.annealing
        switch_until = int(round(steps * (1 - ann.freeze_fraction))) if switch else 0
        bar = None
        if cfg.progress:
            from tqdm.auto import tqdm

            bar = tqdm(total=steps, desc=desc, leave=False, unit="step")
        for k in range(steps):
            if k % REFRESH_EVERY == 0:
                with torch.no_grad():
                    energy.refresh(hand.forward(torch.cat([trans, rot, joints], dim=-1)))
            frac = k / max(1, steps - 1)
            scale = cfg.lr_decay + (1 - cfg.lr_decay) * 0.5 * (1 + math.cos(math.pi * frac))
            pose = torch.cat([trans, rot, joints], dim=-1)
            terms, state = energy(pose, contacts)
            opt.zero_grad()
            terms.total.sum().backward()
            opt.step(scale)
            with torch.no_grad():
                joints.copy_(hand.clamp_joints(joints))
            if k < switch_until:
                with torch.no_grad():
                    temp = ann.temperature_start * (ann.temperature_end / ann.temperature_start) ** (k / max(1, switch_until - 1))
                    old = terms.contact_energy
                    prop = propose_switch(contacts, len(self.candidates), ann.switch_probability, generator)
                    new = energy.contact_energy(energy.contact_terms(state, prop))
                    u = torch.rand(old.shape, generator=generator, dtype=old.dtype).to(old.device)
                    accept = u < torch.exp(((old - new) / temp).clamp(max=0.0))
                    contacts = torch.where(accept[:, None], prop, contacts)
            if bar is not None:
                bar.update(1)
                if k % 10 == 0:
                    bar.set_postfix(energy=f"{float(terms.total.mean()):.3g}")
        if bar is not None:
            bar.close()
        with torch.no_grad():
            final = torch.cat([trans, rot, joints], dim=-1).detach()
            final = hand.make_pose(*hand.split_pose(final))  # clean rotation for files
        return final, contacts

    # ------------------------------------------------------------------ evaluation
    def evaluate(self, poses: Tensor, contacts: Tensor) -> tuple[list[dict], list[str | None]]:
        """Metrics and the first failed filter (None: passed) of each pose."""
        cfg, hand, acc = self.config, self.hand, self.config.acceptance
        with torch.no_grad():
            self.energy.refresh(hand.forward(poses))
            terms, state = self.energy(poses, contacts)
            pts = state.surface_points
            obj_pts = self.obj.points.to(pts)
            pen_obj = torch.relu(-hand.signed_distance(state, obj_pts)).max(-1).values
            pen_hand = torch.relu(-self.exact_sdf(pts)).max(-1).values
            pen = torch.maximum(pen_obj, pen_hand)
            spen = self.self_collision.max_depth(state) if self.self_collision is not None else torch.zeros_like(pen)
            bad_touch, touched, share = self.task_compliance(pts, acc.contact_threshold, acc.disallowed_threshold)
        metrics, reasons = [], []
        n = cfg.contacts
        for i in range(len(poses)):
            m = {f"energy_{k}": _round_float(v[i]) for k, v in terms.as_dict().items()}
            m.update(
                penetration_mm=_round_float(pen[i] * MM, 3),
                contact_distance_mm=_round_float(terms.distance[i] / n * MM, 3),
                self_penetration_mm=_round_float(spen[i] * MM, 3),
                task_contact_share=_round_float(share[i], 4),
            )
            if not self.region.task_free:
                m["task_parts"] = list(self.region.allowed_parts)
            reason = None
            if float(pen[i]) > acc.max_penetration:
                reason = "penetration"
            elif float(terms.distance[i]) / n > acc.max_contact_distance:
                reason = "contact_distance"
            elif float(spen[i]) > acc.max_self_penetration:
                reason = "self_penetration"
            elif not self.region.task_free and bool(bad_touch[i]):
                reason = "touches_disallowed_parts"
            elif acc.require_touch and not bool(touched[i]):
                reason = "no_contact"
            metrics.append(m)
            reasons.append(reason)
        return metrics, reasons

    def task_compliance(self, hand_points: Tensor, threshold: float, disallowed_threshold: float) -> tuple[Tensor, Tensor, Tensor]:
        """Contact map of each grasp on the region samples (B, P, 3 hand points) →
        touches a disallowed part (contact ≥ ``disallowed_threshold``) (B,), touches an
        allowed part (contact ≥ ``threshold``) (B,), share of the contact
        mass on allowed parts (B,). Only samples within ``COMPLIANCE_RADIUS`` of the hand are
        evaluated (beyond it the aligned distance exceeds 2.5 σ and c < 0.002).

        The region is known by samples, and the surface between them can come closer to the
        hand than any sample. A disallowed sample therefore counts with its aligned distance
        shortened by the samples' median spacing (:attr:`region_spacing`): the contact a
        surface point about one spacing away could reach. Without it a grasp whose contact
        reached 0.5 on a disallowed part between samples passed the 0.4 threshold."""
        from scipy.spatial import cKDTree

        reg = self.region.to(hand_points.device, hand_points.dtype)
        bad, touched, share = [], [], []
        tree = cKDTree(reg.points.double().cpu().numpy())
        for b in range(hand_points.shape[0]):
            near = tree.query_ball_point(hand_points[b].double().cpu().numpy(), r=COMPLIANCE_RADIUS)
            idx = sorted({i for row in near for i in row})
            if not idx:
                bad.append(False), touched.append(False), share.append(0.0)
                continue
            idx = torch.as_tensor(idx, device=hand_points.device)
            distance, _ = aligned_distance(reg.points[idx], reg.normals[idx], hand_points[b : b + 1])
            c = contact_from_distance(distance[0])
            reach = contact_from_distance((distance[0] - self.region_spacing).clamp_min(0))
            allowed = reg.allowed[idx]
            bad.append(bool(((reach >= disallowed_threshold) & ~allowed).any()))
            touched.append(bool(((c >= threshold) & allowed).any()))
            share.append(float((c * allowed).sum() / c.sum().clamp_min(1e-9)))
        dev = hand_points.device
        return torch.tensor(bad, device=dev), torch.tensor(touched, device=dev), torch.tensor(share, device=dev)

    def simulate(self, poses: Tensor, seed: int) -> list:
        if self.obj.mesh is None:
            raise SynthesisError("the object is a point cloud without a mesh; simulators need a mesh (pass simulator=None)")
        return self.simulator.evaluate(self.hand, poses, self.obj.mesh, protocol=self.config.protocol, seed=seed, trials=self.config.trials)

    def _judge(self, poses: Tensor, contacts: Tensor, seed: int, result: SynthesisResult) -> tuple[list[int], list[dict]]:
        """Filters then simulator; returns accepted row indices and every row's metrics."""
        metrics, reasons = self.evaluate(poses, contacts)
        passed = [i for i, r in enumerate(reasons) if r is None]
        for r in reasons:
            if r is not None:
                result.rejected[r] = result.rejected.get(r, 0) + 1
        result.passed_filters += len(passed)
        accepted = passed
        if self.simulator is not None and passed:
            sims = self.simulate(poses[passed], seed)
            accepted = []
            for i, res in zip(passed, sims):
                metrics[i].update(
                    sim_success=bool(res.success),
                    sim_success_rate=_round_float(res.success_rate, 4),
                    sim_penetration_mm=None if res.penetration is None else _round_float(res.penetration * MM, 3),
                    coverage=None if res.coverage is None else _round_float(res.coverage, 4),
                    simulator=res.simulator,
                )
                if res.error:
                    metrics[i]["sim_error"] = res.error
                if res.success:
                    accepted.append(i)
                else:
                    result.rejected["simulator"] = result.rejected.get("simulator", 0) + 1
        result.accepted += len(accepted)
        return accepted, metrics

    # ------------------------------------------------------------------ entry points
    def run(self, num_grasps: int, seed: int = 0) -> SynthesisResult:
        """Up to ``num_grasps`` accepted grasps (best energy first)."""
        cfg = self.config
        if num_grasps < 1:
            raise ValueError(f"num_grasps must be ≥ 1, got {num_grasps}")
        result = SynthesisResult(self.hand.name, torch.zeros(0, self.hand.pose_dim), [], simulator=getattr(self.simulator, "name", None))
        kept: list[tuple[float, Tensor, dict]] = []
        for rnd in range(cfg.max_rounds):
            g = torch.Generator().manual_seed(int(seed) * 7919 + rnd)
            poses0 = self.initial_poses(cfg.restarts, g)
            contacts0 = initial_contacts(self.hand, self.candidates, cfg.restarts, cfg.contacts, g)
            poses, contacts = self.optimise(poses0, contacts0, cfg.steps, g, desc=f"synthesis round {rnd + 1}")
            if cfg.settle_steps > 0:
                poses, contacts = self.optimise(poses, self.nearest_contacts(poses), cfg.settle_steps, g,
                                                desc=f"settle round {rnd + 1}", lr_scale=0.5, switch=False)
            result.attempted += cfg.restarts
            result.rounds += 1
            accepted, metrics = self._judge(poses, contacts, int(seed) + rnd, result)
            for i in accepted:
                kept.append((metrics[i]["energy_total"], poses[i].cpu(), metrics[i]))
            if len(kept) >= num_grasps:
                break
        kept.sort(key=lambda t: t[0])
        kept = kept[:num_grasps]
        if kept:
            result.poses = torch.stack([k[1] for k in kept])
            result.metrics = [dict(k[2], source="synthesised") for k in kept]
        return result

    def refine(self, init_poses: Tensor, *, copies: int = 4, steps: int | None = None, seed: int = 0,
               noise: tuple[float, float, float] = (0.005, 0.1, 0.05), lr_scale: float = 1.0) -> tuple[list[Tensor | None], list[dict | None], SynthesisResult]:
        """Refine given poses (K, 9 + D) on this object: each starts ``copies`` restarts
        (the pose itself and jittered ones: translation, rotation-6D and joint noise std),
        contacts = the candidates nearest the surface, step sizes × ``lr_scale``, no contact
        switches (full step sizes: a grasp carried to a thicker instance can start about a
        centimetre inside it, which half steps do not undo in a refinement's few steps).
        The given poses, unchanged, are judged alongside. Per pose, the accepted
        candidate of least energy is returned (None where none passed); each candidate
        counts as one attempt."""
        cfg, hand = self.config, self.hand
        k = init_poses.shape[0]
        g = torch.Generator().manual_seed(int(seed) * 7919 + 17)
        rep = init_poses.to(hand.device, hand.dtype).repeat_interleave(copies, dim=0).clone()
        jitter = torch.randn(rep.shape, generator=g, dtype=rep.dtype).to(rep.device)
        scale = torch.cat([
            torch.full((3,), noise[0]), torch.full((6,), noise[1]), torch.full((hand.num_joints,), noise[2])
        ]).to(rep)
        first = torch.arange(len(rep), device=rep.device) % copies == 0
        rep = torch.where(first[:, None], rep, rep + jitter * scale)
        rep = hand.make_pose(*hand.split_pose(rep))
        rep[:, 9:] = hand.clamp_joints(rep[:, 9:])
        contacts0 = self.nearest_contacts(rep)
        poses, contacts = self.optimise(rep, contacts0, steps or cfg.steps, g, desc="refine", lr_scale=lr_scale, switch=False)
        # the carried poses themselves compete too (a grasp that already fits needs no change)
        given = init_poses.to(hand.device, hand.dtype)
        poses = torch.cat([poses, hand.make_pose(*hand.split_pose(given))])
        contacts = torch.cat([contacts, self.nearest_contacts(given)])
        owner = torch.cat([torch.arange(k).repeat_interleave(copies), torch.arange(k)]).tolist()
        result = SynthesisResult(hand.name, torch.zeros(0, hand.pose_dim), [], simulator=getattr(self.simulator, "name", None))
        result.attempted = len(poses)
        result.rounds = 1
        accepted, metrics = self._judge(poses, contacts, int(seed), result)
        best_pose: list[Tensor | None] = [None] * k
        best_metric: list[dict | None] = [None] * k
        for i in accepted:
            j = owner[i]
            if best_metric[j] is None or metrics[i]["energy_total"] < best_metric[j]["energy_total"]:
                best_pose[j] = poses[i].cpu()
                best_metric[j] = dict(metrics[i], source="carried")
        return best_pose, best_metric, result
