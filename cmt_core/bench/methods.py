"""The compared methods: each turns one benchmark cell into B grasps of the cell's hand.

Every method gets one selection budget: K candidates per returned grasp (the profile's
``transfer.candidates_per_grasp``), ranked by one rule
(:func:`cmt_core.recovery.score.selection_score`: candidates within the penetration gate
first, then by the method's own energy); no simulator takes part in the selection.

* ``analytical``: cmt's DexGraspNet-style synthesiser (:mod:`cmt_core.synthesis`) run
  directly on the target, with the task's parts when the object has part labels (generated
  objects) and task-free otherwise (real scans). One round of K × B optimisations; the B
  best by the rule are kept, those passing the synthesiser's geometric filters first (the
  paper: "the five grasps with the lowest analytical energy"; no simulator selection).
* ``nn_transfer``: a Tink-like, learning-free transfer: both objects are centred, scaled
  per axis to the target's bounding box and rigidly aligned by ICP; every target point
  copies the contact, part and direction maps of its nearest aligned template point
  (directions carried by the alignment's linear map); then the same robust filter and
  recovery as Ours, with K restarts of its one (deterministic) copy.
* ``ours_contact`` (Ours-Contact): the model samples the contact map only
  (``stop_after="contact"``), samples × restarts candidates; recovery from the contact map alone.
* ``ours`` (Ours): the full pipeline (:class:`~cmt_core.transfer.TransferPipeline`):
  contact → part → direction, robust filter, recovery.
* ablations (paper Table 3): ``ours`` with a retrained checkpoint (:data:`ABLATIONS`), or,
  for ``no_filter``, the main checkpoint without the robust filter.

Every method returns the grasps and its own wall time (seconds, simulation excluded).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import torch
from torch import Tensor

from ..errors import CmtError

METHODS = ("analytical", "nn_transfer", "ours_contact", "ours")
LABELS = {"analytical": "Analytical (cmt synthesis)", "nn_transfer": "NN transfer (Tink-like)",
          "ours_contact": "Ours-Contact", "ours": "Ours"}


@dataclass(frozen=True)
class Ablation:
    """One Table 3 row: the model switches it retrains with, or a pipeline switch."""

    name: str
    label: str
    switches: dict  #: the model switches of its config (empty: no retraining)
    use_filter: bool = True
    config: str | None = None  #: its training config, when not configs/ablation_<name>.toml
    recovery: str = "physics"  #: the pipeline's recovery ("paper": its energy, 1 sample, 2 restarts)

    @property
    def needs_training(self) -> bool:
        return bool(self.switches)

    @property
    def config_file(self) -> str:
        return self.config or f"configs/ablation_{self.name}.toml"


#: Table 3 rows, in the paper's order. w/o A_a keeps a mean-pooled template vector (the
#: target still sees the template, without point-wise attention); w/o A_e decodes the
#: template from h_e alone; cascaded-I: three independent models; cascaded-II: one unified
#: 20-channel model; w/o task text: the text is ignored; w/o robust filter: the main
#: checkpoint with the filter off (no retraining). ``paper`` is the paper's own design (the
#: template reaches the target only through A_a; epsilon prediction), trained by the same recipe.
ABLATIONS: tuple[Ablation, ...] = (
    Ablation("paper", "paper's design (no prior, eps)", {"prior": {"enabled": False}, "prediction": "epsilon"},
             config="configs/paper.toml"),
    Ablation("no_aa", "w/o A_a", {"adapt_target": "pooled"}),
    Ablation("no_ae", "w/o A_e", {"adapt_template": "none"}),
    Ablation("cascade_independent", "w/o cascade-I (independent)", {"cascade": "independent"}),
    Ablation("cascade_unified", "w/o cascade-II (unified)", {"cascade": "unified"}),
    Ablation("no_text", "w/o task text", {"use_text": False}),
    Ablation("no_filter", "w/o robust filter", {}, use_filter=False),
    Ablation("paper_recovery", "paper's recovery (energy, 1 sample x 2 restarts)", {}, recovery="paper"),
)
ABLATION_NAMES = tuple(a.name for a in ABLATIONS)


def get_ablation(name: str) -> Ablation:
    for a in ABLATIONS:
        if a.name == name:
            return a
    raise CmtError(f"unknown ablation {name!r}; known: {', '.join(ABLATION_NAMES)}")


def train_command(ablation: Ablation, out_dir: str | Path = "runs/ablations", data: str = "shipped_work") -> str:
    """The exact command that trains ``ablation`` on the shipped model's data (the pairs of
    the 16 seen categories of ``scripts/train_shipped_model.sh``'s WORK_DIR, plus its mug
    items), into ``out_dir/<name>`` where ``cmt bench --ablations out_dir`` finds it."""
    return (f"cmt train --data $(python benchmarks/run_benchmark.py seen-pairs {data}) "
            f"--out {Path(out_dir) / ablation.name} --config {ablation.config_file}")


@dataclass
class MethodOutput:
    poses: Tensor  #: (B, 9 + D) grasps in the target object's frame
    seconds: float  #: wall time of the method (no simulation, no evaluation)
    info: dict = field(default_factory=dict)


# ----------------------------------------------------------------------------- shared pieces
def _template(ctx, cell):
    from ..grasp_file import load_grasp_file

    gs = load_grasp_file(cell.template_grasps)
    if not gs.grasps:
        raise CmtError(f"{cell.template_grasps} holds no template grasps (the data build kept none)")
    return gs


def _recover(ctx, hand, cloud, maps, grasps: int, samples: int, config, *, use_filter=True):
    """``grasps`` grasps of ``hand`` from ``maps`` (an :class:`~cmt_core.maps.ObjectMaps` of
    ``grasps × samples`` rows) on ``cloud``: the best of samples × restarts candidates each."""
    from ..recovery.from_maps import build_targets
    from ..transfer.stages import recover_grasps

    sdf = cloud.sdf("grid")
    targets, _ = build_targets(hand, cloud.points, cloud.normals, maps, use_filter=use_filter)
    return recover_grasps(hand, targets, cloud.points, cloud.normals, sdf, config, grasps, samples)


def align_clouds(src: np.ndarray, dst: np.ndarray, iterations: int = 15) -> tuple[np.ndarray, np.ndarray]:
    """Affine map x → L x + t taking cloud ``src`` (M, 3) onto ``dst`` (N, 3): bounding-box
    centres matched, per-axis extents scaled to ``dst``'s, then ICP rotations about the
    matched centres (:func:`~cmt_core.objects.align.icp`, each source point to its nearest
    target point, at most ``iterations`` rounds, from the identity: generated instances
    share a frame). Returns L (3, 3) and t (3,)."""
    from ..objects.align import icp

    c_s = (src.max(0) + src.min(0)) / 2
    c_d = (dst.max(0) + dst.min(0)) / 2
    ext_s = np.maximum(src.max(0) - src.min(0), 1e-6)
    ext_d = np.maximum(dst.max(0) - dst.min(0), 1e-6)
    S = np.diag(ext_d / ext_s)
    x = torch.as_tensor((src - c_s) @ S.T, dtype=torch.float64)
    y = torch.as_tensor(dst - c_d, dtype=torch.float64)
    R, _ = icp(x, y, iterations=iterations, symmetric=False, translation=False, tolerance=1e-7)
    L = R.numpy() @ S
    return L, c_d - L @ c_s


def _rank(hand, poses: Tensor, cloud, energy: Tensor) -> Tensor:
    """(B,) the shared selection rule's score of poses on ``cloud`` given their own energy."""
    from ..recovery.score import candidate_features, selection_score

    feats = candidate_features(hand, poses.detach(), cloud.points, cloud.normals, cloud.sdf("grid"))
    return selection_score(feats, energy.to(feats.closure.dtype))


def _warm_text(model, text: str) -> None:
    """Load the (lazy) text encoder outside the timed region."""
    if model.config.ablation.use_text:
        model.encode_text([text])


# ----------------------------------------------------------------------------- the methods
def run_analytical(ctx, cell) -> MethodOutput:
    from ..synthesis import GraspSynthesis, TaskRegion
    from ..synthesis.contacts import initial_contacts

    hand = ctx.hand(cell.hand)
    cloud = ctx.eval_cloud(cell)
    cfg = ctx.profile.analytical
    t0 = time.perf_counter()
    region = None
    if cell.task_parts is not None and cell.source == "generated":
        from ..data.categories.labelled import load_labelled

        region = TaskRegion.from_labelled_mesh(load_labelled(cell.mesh), list(cell.task_parts), approach=cell.approach,
                                               n=cfg.region_points, seed=0)
    synth = GraspSynthesis(hand, cloud, region, replace(cfg, progress=False), simulator=None)
    g = torch.Generator().manual_seed(ctx.seed(cell))
    restarts = cell.grasps * ctx.profile.transfer.candidates_per_grasp  # the shared budget
    poses0 = synth.initial_poses(restarts, g)
    contacts0 = initial_contacts(hand, synth.candidates, restarts, cfg.contacts, g)
    poses, contacts = synth.optimise(poses0, contacts0, cfg.steps, g, desc="analytical")
    metrics, reasons = synth.evaluate(poses, contacts)
    score = _rank(hand, poses, cloud, torch.tensor([m["energy_total"] for m in metrics], dtype=torch.float64))
    order = sorted(range(restarts), key=lambda i: (reasons[i] is not None, float(score[i])))[: cell.grasps]
    secs = time.perf_counter() - t0
    passed = sum(1 for i in order if reasons[i] is None)
    return MethodOutput(poses[order].detach(), secs, {"passed_filters": passed, "restarts": restarts,
                                                       "task_region": region is not None})


def run_nn_transfer(ctx, cell) -> MethodOutput:
    from scipy.spatial import cKDTree

    from ..maps import ObjectMaps, maps_from_hand

    thand = ctx.hand(cell.template_hand)  # loading (once per run) is not the method's time
    hand = ctx.hand(cell.hand)
    tcloud = ctx.template_cloud(cell)
    target = ctx.transfer_cloud(cell)
    t0 = time.perf_counter()
    gs = _template(ctx, cell)
    with torch.no_grad():
        tm = maps_from_hand(thand, thand.forward(gs.poses(thand)), tcloud.points, tcloud.normals)
    src = tcloud.points.double().numpy()
    dst = target.points.double().numpy()
    L, t = align_clouds(src, dst)
    _, nn = cKDTree(src @ L.T + t).query(dst)
    nn = torch.as_tensor(nn)
    k = tm.contact.shape[0]
    rows = torch.arange(cell.grasps) % k
    contact = tm.contact[rows][:, nn].float()
    part = tm.part[rows][:, nn].long()
    d = tm.direction[rows][:, nn].double() @ torch.as_tensor(L).T
    direction = torch.nn.functional.normalize(d, dim=-1).float()
    chosen = _recover(ctx, hand, target, ObjectMaps(contact, part, direction), cell.grasps, 1, ctx.copy_recovery_config)
    return MethodOutput(chosen.poses.detach(), time.perf_counter() - t0, {"template_grasps": k})


def run_ours_contact(ctx, cell) -> MethodOutput:
    from ..maps import ObjectMaps
    from ..transfer.stages import sample_maps

    pipe = ctx.pipeline(None)
    model = pipe.model  # loading the model, hands and text encoder is not the method's time
    hand = ctx.hand(cell.hand)
    target = ctx.transfer_cloud(cell, pipe.num_points)
    _warm_text(model, cell.task_text)
    t0 = time.perf_counter()
    gs = _template(ctx, cell)
    tcloud = pipe.load_object(cell.template_object, what="template")
    tmaps = pipe.template_maps(gs, tcloud)
    k = tmaps.batch_size
    per = ctx.profile.transfer.samples_per_grasp
    idx = (torch.arange(cell.grasps * per) // per) % k
    gen = torch.Generator(device=pipe.device).manual_seed(ctx.seed(cell))
    with torch.no_grad():
        got = sample_maps(model, tcloud, tmaps, target, cell.task_text, idx, gen, pipe.config, stop_after="contact")
    chosen = _recover(ctx, hand, target, ObjectMaps(got.contact.cpu()), cell.grasps, per,  # contact only
                      ctx.recovery_config)
    return MethodOutput(chosen.poses.detach().cpu(), time.perf_counter() - t0, {"template_grasps": k})


def run_ours(ctx, cell) -> MethodOutput:
    ablation = get_ablation(cell.ablation) if cell.ablation else None
    pipe = ctx.pipeline(ablation)
    pipe.config = replace(pipe.config, seed=ctx.seed(cell))
    ctx.hand(cell.hand), ctx.hand(cell.template_hand)
    target = ctx.transfer_cloud(cell, pipe.num_points)
    _warm_text(pipe.model, cell.task_text)
    pipe.check_task(cell.task_text)
    t0 = time.perf_counter()
    res = pipe.run(cell.template_grasps, target, cell.task_text, hand=cell.hand, template_object=cell.template_object,
                   num=cell.grasps)
    secs = time.perf_counter() - t0
    return MethodOutput(res.poses.detach().cpu(), secs, {"timings_s": {k: round(v, 3) for k, v in res.timings.items()},
                                                          "reliable_fraction": res.summary().get("reliable_fraction")})


RUNNERS = {"analytical": run_analytical, "nn_transfer": run_nn_transfer, "ours_contact": run_ours_contact, "ours": run_ours}


def run_method(ctx, cell) -> MethodOutput:
    """Grasps of ``cell.method`` for one cell (an ablation cell runs ``ours``)."""
    try:
        fn = RUNNERS[cell.method]
    except KeyError:
        raise CmtError(f"unknown method {cell.method!r}; known: {', '.join(RUNNERS)}") from None
    return fn(ctx, cell)
