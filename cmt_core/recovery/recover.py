"""GraspRecovery: poses of any hand from contact / part / direction maps (docs/recovery.md).

>>> recovery = GraspRecovery(hand, RecoveryConfig())            # doctest: +SKIP
>>> result = recovery.recover(targets, object_sdf)               # doctest: +SKIP
>>> result.poses.shape                                           # doctest: +SKIP
torch.Size([B, 9 + D])
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import torch
from torch import Tensor

from ..hands.model import HandModel
from .config import RecoveryConfig
from .energy import CM, RecoveryEnergy
from .init import approach_init, fit_part_centres, kabsch_init, perturb, pose_adam, roll_angles
from .targets import RecoveryTargets, describe_missing, remap_parts


#: how a restart was started: a rigid fit of the hand's part centres to the filter's
#: estimates, a palm approach of the contact region, or a pose the caller gave
INIT_KINDS = ("part_centres", "contact", "given")


@dataclass
class RecoveryResult:
    """Best pose per requested grasp, with its energy terms, and every restart's pose."""

    poses: Tensor  #: (B, 9 + D)
    energy: Tensor  #: (B,) total energy of the chosen restart
    terms: dict[str, Tensor]  #: each term (B,)
    all_energy: Tensor  #: (B, R) final energy of every restart
    history: Tensor  #: (steps,) mean total energy per step (for plots and checks)
    candidates: Tensor | None = None  #: (B, R, 9 + D) the final pose of every restart
    #: (B, R) int64 index into :data:`INIT_KINDS`: how each restart started
    candidate_init: Tensor | None = None
    #: (B,) bool: recovered from contact and closure alone (too few valid part centres)
    contact_only: Tensor | None = None
    chosen: Tensor | None = None  #: (B,) int64, the restart kept in ``poses``

    def init_kinds(self) -> list[str]:
        """How the kept restart of each grasp was started (an :data:`INIT_KINDS` name)."""
        if self.candidate_init is None or self.chosen is None:
            return ["unknown"] * self.poses.shape[0]
        picked = self.candidate_init.gather(1, self.chosen[:, None])[:, 0]
        return [INIT_KINDS[int(k)] for k in picked]


def _select_points(contact: Tensor, count: int, generator: torch.Generator) -> Tensor:
    """(B, N) contact → (B, S) indices: the contact points first, then a random rest."""
    b, n = contact.shape
    s = min(count, n)
    noise = torch.rand(b, n, generator=generator, dtype=contact.dtype).to(contact.device)
    score = torch.where(contact > 0.05, 2 + contact, noise)
    return score.topk(s, dim=-1).indices


class GraspRecovery:
    """Batched optimisation of the recovery energy with restarts, for one hand."""

    def __init__(self, hand: HandModel, config: RecoveryConfig = RecoveryConfig()):
        self.hand = hand
        self.config = config

    def prepare_targets(self, targets: RecoveryTargets) -> RecoveryTargets:
        """Re-express the part map in this hand's parts; warn about parts it lacks."""
        if targets.part is None:
            return targets
        missing = describe_missing(self.hand.part_mask, targets.part[targets.contact > self.config.contact_threshold])
        if missing:
            warnings.warn(
                f"{self.hand.name} lacks parts the maps use ({', '.join(missing)}); "
                "their points go to the nearest part of the same finger, or to contact only",
                stacklevel=3,
            )
        part = remap_parts(targets.part, self.hand.part_mask)
        valid = targets.part_valid
        centres = targets.part_centres
        return RecoveryTargets(
            targets.points, targets.normals, targets.contact, part, targets.direction, targets.reliable, centres, valid
        )

    def contact_only(self, targets: RecoveryTargets) -> Tensor:
        """(B,) bool: the grasps recovered without their part and direction maps.

        A grasp whose robust filter validated fewer than ``min_valid_parts`` part centres
        (three are the fewest a rigid fit of the hand can use) is recovered from its contact
        map and the closure term, from palm approaches of its contact region."""
        b = targets.batch_size
        if targets.part is None or targets.part_valid is None or self.config.min_valid_parts <= 0:
            return torch.zeros(b, dtype=torch.bool, device=self.hand.device)
        valid = (targets.part_valid & self.hand.part_mask[None]).sum(-1)
        return (valid < self.config.min_valid_parts).to(self.hand.device)

    def initial_poses(
        self, targets: RecoveryTargets, init_poses: Tensor | None, generator: torch.Generator,
        contact_only: Tensor | None = None,
    ) -> tuple[Tensor, Tensor]:
        """(B·R, 9 + D) starts, restart r of grasp b at row b·R + r, and (B·R,) their
        :data:`INIT_KINDS` index.

        Half the restarts of a grasp with enough valid part centres start from the rigid fit
        of the open hand's part centres; the others (every restart of a contact-only grasp)
        approach the contact region palm first, at evenly spread roll angles."""
        cfg, hand = self.config, self.hand
        b, r = targets.batch_size, cfg.restarts
        rolls = roll_angles(r, hand.dtype).to(hand.device).repeat(b)
        rep = targets.repeat(r)
        poses = approach_init(hand, rep.points, rep.normals, rep.contact, rolls, cfg.init_standoff, cfg.contact_threshold)
        kind = torch.full((b * r,), INIT_KINDS.index("contact"), dtype=torch.long, device=hand.device)
        slot = torch.arange(b * r, device=hand.device) % r
        if targets.part_centres is not None and targets.part_valid is not None:
            kab, ok = kabsch_init(hand, rep.part_centres, rep.part_valid, cfg.init_standoff)
            use = ok & (slot % 2 == 0)  # half the restarts start from the part-centre fit
            if contact_only is not None:
                use = use & ~contact_only.repeat_interleave(r)
            poses = torch.where(use[:, None], kab, poses)
            kind = torch.where(use, INIT_KINDS.index("part_centres"), kind)
        noisy = perturb(poses, hand, cfg.init_rotation_noise, cfg.init_translation_noise, generator)
        poses = torch.where((slot == 0)[:, None], poses, noisy)
        if init_poses is not None:
            # a given start (a template's pose, say) is used as it is, for restart 1 and
            # every fourth after it
            init = init_poses.to(hand.device, hand.dtype).repeat_interleave(r, dim=0)
            given = slot % 4 == 1
            poses = torch.where(given[:, None], init, poses)
            kind = torch.where(given, INIT_KINDS.index("given"), kind)
        return poses, kind

    def recover(
        self,
        targets: RecoveryTargets,
        object_sdf,
        *,
        init_poses: Tensor | None = None,
    ) -> RecoveryResult:
        """Optimise ``config.restarts`` starts per target row and keep the best of each.

        object_sdf: callable (B, M, 3) → (B, M) signed distance (negative inside).
        init_poses: optional (B, 9 + D) starting poses (e.g. the template's pose), used for
        a quarter of the restarts.
        """
        cfg, hand = self.config, self.hand
        g = torch.Generator().manual_seed(cfg.seed)
        targets = self.prepare_targets(targets)
        b, r = targets.batch_size, cfg.restarts
        contact_only = self.contact_only(targets)
        start, start_kind = self.initial_poses(targets, init_poses, g, contact_only)
        start = start.detach()
        rep = targets.repeat(r)
        rep_contact_only = contact_only.repeat_interleave(r)
        if cfg.centre_fit_steps > 0 and rep.part_centres is not None and rep.part_valid is not None:
            valid = rep.part_valid & ~rep_contact_only[:, None]
            start = fit_part_centres(hand, start, rep.part_centres, valid, cfg.centre_fit_steps)
        index = _select_points(rep.contact, cfg.contact_points, g)
        energy = RecoveryEnergy(
            hand, rep, object_sdf, cfg.weights, index, cfg.contact_threshold, cfg.cull_sdf,
            contact_only=rep_contact_only, closure_margin=cfg.closure_margin, closure_parts=cfg.closure_parts,
            active_pairs=cfg.active_pairs, pair_candidates=cfg.pair_candidates,
        )

        final, history = self._optimise(energy, start)
        with torch.no_grad():
            terms, _ = energy(final)
            total = terms.total.reshape(b, r)
            extra = self._object_in_hand(energy, final) if cfg.select_object_penetration else {}
            score = total
            if extra:
                score = total + (cfg.weights.hand * cfg.weights.penetration * extra["object_in_hand"]).reshape(b, r)
            best = score.argmin(-1)
            rows = torch.arange(b, device=best.device) * r + best
            # re-orthonormalise the rotation part so files hold a clean rotation
            chosen = hand.make_pose(*hand.split_pose(final[rows]))
            every = hand.make_pose(*hand.split_pose(final)).reshape(b, r, -1)
        return RecoveryResult(
            poses=chosen.detach(),
            energy=total.gather(1, best[:, None])[:, 0],
            terms={k: v.reshape(b, r).gather(1, best[:, None])[:, 0] for k, v in {**terms.as_dict(), **extra}.items()},
            all_energy=total,
            history=history,
            candidates=every.detach(),
            candidate_init=start_kind.reshape(b, r),
            contact_only=contact_only,
            chosen=best,
        )

    def _schedule(self, opt: torch.optim.Optimizer):
        """Cosine decay of every learning rate to ``lr_final_fraction``: large steps to move,
        small ones to settle (None: constant rates)."""
        cfg = self.config
        if cfg.lr_final_fraction == 1.0:
            return None
        return torch.optim.lr_scheduler.LambdaLR(
            opt,
            lambda k: cfg.lr_final_fraction
            + (1 - cfg.lr_final_fraction) * 0.5 * (1 + math.cos(math.pi * k / max(1, cfg.steps))),
        )

    def _optimise(self, energy: RecoveryEnergy, start: Tensor) -> tuple[Tensor, Tensor]:
        """``config.steps`` Adam steps of ``energy`` from (N, 9 + D) starts.

        Returns the final (N, 9 + D) poses (detached; joints inside their limits) and the
        (steps,) mean total energy per step."""
        cfg, hand = self.config, self.hand
        trans, rot, joints = (x.clone().requires_grad_(True) for x in hand.split_pose(start, "6d"))
        opt = pose_adam(
            [
                {"params": [trans], "lr": cfg.lr_translation},
                {"params": [rot], "lr": cfg.lr_rotation},
                {"params": [joints], "lr": cfg.lr_joints},
            ]
        )
        sched = self._schedule(opt)
        history = torch.zeros(cfg.steps)
        steps = range(cfg.steps)
        if cfg.progress:
            from tqdm.auto import tqdm

            steps = tqdm(steps, desc=f"recover {hand.name}", unit="step")
        for step in steps:
            opt.zero_grad(set_to_none=True)
            refresh = step % max(1, cfg.nearest_refresh) == 0
            terms, _ = energy(torch.cat([trans, rot, joints], dim=-1), refresh=refresh)
            terms.total.sum().backward()
            opt.step()
            if sched is not None:
                sched.step()
            with torch.no_grad():
                joints.copy_(hand.clamp_joints(joints))
            history[step] = terms.total.detach().mean().cpu()
        return torch.cat([trans, rot, joints], dim=-1).detach(), history

    def _object_in_hand(self, energy: RecoveryEnergy, final: Tensor) -> dict[str, Tensor]:
        """``{"object_in_hand": (N,)}``: object points inside the hand at the final poses (cm).

        The paper's energy sees hand points inside the object only; a thin part (a handle)
        can pass between hand samples into a finger, so restarts are then chosen on the
        energy plus this penetration."""
        hand = self.hand
        inside = torch.cat([
            torch.relu(-hand.signed_distance(hand.forward(poses), points)).sum(-1) * CM
            for poses, points in zip(final.split(64), energy.points.split(64))  # bounded memory
        ])
        return {"object_in_hand": inside}
