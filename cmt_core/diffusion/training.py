"""Training loop of the transfer model (paper A.3: Adam, lr 2e-4, the two branches jointly).

One entry point for one process and for ``torchrun`` (DistributedDataParallel; gloo on CPU,
nccl on GPU; any number of processes and nodes). Under torchrun every rank reads the same
files, takes its share of each epoch's seeded permutation, and rank 0 alone validates,
writes checkpoints and shows progress.

Output directory::

    OUT/run_config.json             model + train config of the run
    OUT/metrics.jsonl               one JSON object per log interval and per validation
    OUT/text_cache/                 task-text embeddings (one .npy per text)
    OUT/checkpoints/step-XXXXXXXX/  checkpoints (see :mod:`.checkpoint`), newest named in
    OUT/checkpoints/latest

Validation: the contact error on pairs whose *target objects* are held out of training,
RMS per point between the sampled contact map (DDIM, few steps, fixed seed) and the true
one, averaged over pairs (:func:`contact_error`).

Resuming restores the weights, the optimizer, the step and the RNG state; the data order
is a function of (seed, epoch), so a resumed run sees the batches the interrupted one
would have seen (on CPU, a resumed single-process run reproduces the uninterrupted one
exactly). Ctrl-C in a single process writes a checkpoint of the current step before
stopping; under torchrun, resume from the last periodic checkpoint.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import random
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator, Mapping, Sequence

import torch
import torch.distributed as dist
from torch import Tensor
from torch.utils.data import DataLoader

from ..errors import CheckpointError, CmtError
from .checkpoint import (
    load_checkpoint, read_checkpoint_config, resolve_checkpoint, save_checkpoint, upgrade_model_dict, write_latest,
)
from .config import ModelConfig, build_config, read_config_file
from .data import MapPairDataset, PairSource, collate_map_pairs, split_by_object
from .evaluation import sample_batch
from .model import CascadedTransferModel
from .text import TextEncoderLike, build_text_encoder


@dataclass(frozen=True)
class TrainConfig:
    """How to train (the ``train`` table of a config file). Paper: Adam, lr 2e-4."""

    lr: float = 2e-4
    batch_size: int = 8  #: per process
    max_steps: int = 20000
    seed: int = 0
    grad_clip: float = 1.0  #: max gradient norm; 0 disables clipping
    num_workers: int = 0  #: DataLoader worker processes
    log_every: int = 10
    val_every: int = 500
    val_at_start: bool = True  #: validate the untrained model too (step 0), as a baseline
    val_fraction: float = 0.1  #: share of target objects held out (when no --val-data)
    #: Regular expression of the object ids held out instead of ``val_fraction`` (e.g.
    #: ``"_000[78]$"``: instances 7 and 8 of every category); "" uses ``val_fraction``.
    val_objects: str = ""
    #: Rotate each training pair about the up axis by up to this many radians (0: off).
    yaw_augment: float = 0.0
    val_max_pairs: int = 32
    val_sampler_steps: int = 10  #: DDIM steps for validation sampling
    checkpoint_every: int = 500
    keep_checkpoints: int = 3

    def __post_init__(self) -> None:
        if self.batch_size < 1 or self.max_steps < 0 or self.lr <= 0:
            raise ValueError("train: batch_size >= 1, max_steps >= 0 and lr > 0 are required")
        for name in ("log_every", "val_every", "checkpoint_every", "keep_checkpoints", "val_sampler_steps"):
            if getattr(self, name) < 1:
                raise ValueError(f"train.{name} must be >= 1")

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> "TrainConfig":
        return build_config(cls, data, "train")


def load_run_config(path: str | Path | None) -> tuple[ModelConfig, TrainConfig]:
    """Model and train configs from one JSON/TOML file with ``model`` and ``train`` tables."""
    if path is None:
        return ModelConfig(), TrainConfig()
    data = read_config_file(path)
    unknown = sorted(set(data) - {"model", "train"})
    if unknown:
        raise ValueError(f"{str(path)!r}: unknown tables {unknown}; use [model] and [train]")
    return ModelConfig.from_dict(data.get("model", {})), TrainConfig.from_dict(data.get("train", {}))


@dataclass
class TrainResult:
    """What a run did: the last step, its validation history and its newest checkpoint."""

    step: int
    validation: list[dict[str, float]] = field(default_factory=list)
    checkpoint: Path | None = None
    interrupted: bool = False


def contact_error(predicted: Tensor, truth: Tensor) -> Tensor:
    """Per-pair RMS over points of (predicted - true) contact: (B, N), (B, N) -> (B,)."""
    return (predicted - truth).square().mean(-1).sqrt()


def contact_iou(predicted: Tensor, truth: Tensor, threshold: float = 0.5) -> Tensor:
    """Per-pair intersection over union of the points with contact >= ``threshold``:
    (B, N), (B, N) -> (B,); 1 where neither map has such a point."""
    p, t = predicted >= threshold, truth >= threshold
    union = (p | t).sum(-1)
    return torch.where(union > 0, (p & t).sum(-1) / union.clamp(min=1), torch.ones_like(union, dtype=torch.float32)).float()


# ------------------------------------------------------------------------- distributed
@dataclass(frozen=True)
class DistInfo:
    rank: int = 0
    world_size: int = 1
    local_rank: int = 0

    @property
    def is_main(self) -> bool:
        return self.rank == 0


def setup_distributed(device: str) -> tuple[DistInfo, torch.device]:
    """Join the torchrun process group if there is one; pick this rank's device."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    rank = int(os.environ.get("RANK", "0"))
    local = int(os.environ.get("LOCAL_RANK", "0"))
    dev = torch.device(device)
    if dev.type == "cuda":
        if not torch.cuda.is_available():
            raise CmtError("--device cuda was asked for but no CUDA GPU is visible; use --device cpu")
        dev = torch.device("cuda", local if world > 1 else (dev.index or 0))
        torch.cuda.set_device(dev)
    if world > 1 and not dist.is_initialized():
        dist.init_process_group(backend="nccl" if dev.type == "cuda" else "gloo")
    if world > 1:
        rank, world = dist.get_rank(), dist.get_world_size()
    return DistInfo(rank, world, local), dev


def _barrier(info: DistInfo) -> None:
    if info.world_size > 1:
        dist.barrier()


# ------------------------------------------------------------------------------ data
def epoch_batches(num_items: int, batch_size: int, epoch: int, seed: int, info: DistInfo) -> list[list[int]]:
    """This rank's batches of one epoch: a seeded permutation, repeated to fill at least
    one global batch, cut into global batches (the ragged end dropped), each split by rank.
    """
    if num_items < 1:
        raise CmtError("the training set is empty")
    g = torch.Generator().manual_seed(seed * 1_000_003 + epoch)
    order = torch.randperm(num_items, generator=g).tolist()
    global_batch = batch_size * info.world_size
    while len(order) < global_batch:
        order += torch.randperm(num_items, generator=g).tolist()
    n_batches = len(order) // global_batch
    out = []
    for b in range(n_batches):
        chunk = order[b * global_batch : (b + 1) * global_batch]
        out.append(chunk[info.rank * batch_size : (info.rank + 1) * batch_size])
    return out


def _batches_forever(dataset: PairSource, subset: list[int], cfg: TrainConfig, info: DistInfo, start_step: int) -> Iterator[dict[str, Any]]:
    """Endless batches starting at global step ``start_step`` (skips what was consumed)."""
    per_epoch = len(epoch_batches(len(subset), cfg.batch_size, 0, cfg.seed, info))
    epoch, skip = divmod(start_step, per_epoch)
    while True:
        dataset.set_epoch(epoch)
        batches = epoch_batches(len(subset), cfg.batch_size, epoch, cfg.seed, info)[skip:]
        batches = [[subset[i] for i in b] for b in batches]
        loader = DataLoader(
            dataset,
            batch_sampler=batches,
            collate_fn=collate_map_pairs,
            num_workers=cfg.num_workers,
            persistent_workers=False,
        )
        yield from loader
        epoch += 1
        skip = 0


# ------------------------------------------------------------------------ validation
@torch.no_grad()
def validate(
    model: CascadedTransferModel,
    dataset: PairSource,
    indices: Sequence[int],
    *,
    batch_size: int,
    sampler_steps: int,
    seed: int,
    ious: list[float] | None = None,
) -> float:
    """Mean contact error (RMS per point) of sampled contact maps on ``indices``; with
    ``ious`` given, each pair's contact IoU (points with contact >= 0.5) is appended to it."""
    if not indices:
        return float("nan")
    errors = []
    dev = model.device
    gen = torch.Generator(device=dev).manual_seed(seed)
    for start in range(0, len(indices), batch_size):
        batch = collate_map_pairs([dataset[i] for i in indices[start : start + batch_size]])
        out = sample_batch(model, batch, sampler_steps, gen, stop_after="contact")
        errors.append(contact_error(out["contact"].cpu(), batch["target_contact"]))
        if ious is not None:
            ious.extend(contact_iou(out["contact"].cpu(), batch["target_contact"]).tolist())
    return float(torch.cat(errors).mean())


# --------------------------------------------------------------------------- training
def make_optimizer(model: torch.nn.Module, lr: float) -> torch.optim.Optimizer:
    """Adam (paper A.3), the fused kernel where the parameters allow it (CPU and CUDA)."""
    try:
        return torch.optim.Adam(model.parameters(), lr=lr, fused=True)
    except (RuntimeError, TypeError, ValueError):
        return torch.optim.Adam(model.parameters(), lr=lr)


def _rng_state() -> dict[str, Any]:
    state: dict[str, Any] = {"torch_rng": torch.get_rng_state()}
    if torch.cuda.is_available():
        state["cuda_rng"] = torch.cuda.get_rng_state_all()
    return state


def _set_rng_state(state: Mapping[str, Any]) -> None:
    if "torch_rng" in state:
        torch.set_rng_state(state["torch_rng"])
    if "cuda_rng" in state and torch.cuda.is_available():
        try:
            torch.cuda.set_rng_state_all(state["cuda_rng"])
        except RuntimeError:  # a different number of GPUs than before; keep fresh state
            pass


def _prune(checkpoints: Path, keep: int) -> None:
    steps = sorted(p for p in checkpoints.glob("step-*") if p.is_dir())
    for old in steps[:-keep]:
        shutil.rmtree(old, ignore_errors=True)


def _progress(total: int, initial: int, enabled: bool):
    from tqdm.auto import tqdm

    return tqdm(total=total, initial=initial, disable=not enabled, desc="cmt train", unit="step", dynamic_ncols=True)


def train(
    data: str | Path | Sequence[str | Path],
    out: str | Path,
    *,
    model_config: ModelConfig | None = None,
    train_config: TrainConfig | None = None,
    resume: bool = False,
    val_data: str | Path | Sequence[str | Path] | None = None,
    device: str = "cpu",
    text_encoder: TextEncoderLike | None = None,
    progress: bool = True,
    log: Callable[[str], None] | None = None,
) -> TrainResult:
    """Train (or resume training) a :class:`CascadedTransferModel` on map pairs.

    ``data``: a directory of ``.npz`` pairs, a file, or a list of files
    (:mod:`.data`). ``val_data``: pairs to validate on; without it whole target objects
    are held out of ``data`` (``train_config.val_fraction``). ``resume``: continue from the
    newest checkpoint in ``out`` (its model config is used; a different ``model_config``
    is refused). Returns a :class:`TrainResult`.
    """
    out = Path(out)
    info, dev = setup_distributed(device)
    tcfg = train_config or TrainConfig()
    mcfg = model_config
    def say(msg: str) -> None:
        if log is not None:
            from tqdm.auto import tqdm

            with tqdm.external_write_mode():  # keep an active progress bar intact
                log(msg)
    ckdir = out / "checkpoints"

    start_step = 0
    loaded = None
    if resume:
        try:
            resolve_checkpoint(out)
        except CheckpointError as exc:
            raise CheckpointError(f"--resume: {exc}") from exc
        meta = read_checkpoint_config(out)
        saved_cfg = ModelConfig.from_dict(upgrade_model_dict(meta["model"]))
        loaded = load_checkpoint(out, map_location=dev, expected_config=mcfg or saved_cfg, text_encoder=text_encoder)
        mcfg = loaded.model.config
        start_step = loaded.step
    mcfg = mcfg or ModelConfig()

    torch.manual_seed(tcfg.seed + 7919 * info.rank)
    random.seed(tcfg.seed + info.rank)

    dataset = MapPairDataset(data, num_points=mcfg.num_points, seed=tcfg.seed, train=True, yaw=tcfg.yaw_augment)
    if val_data is not None:
        train_idx = list(range(len(dataset)))
        val_set: PairSource = MapPairDataset(val_data, num_points=mcfg.num_points, seed=tcfg.seed, train=False)
        val_idx = list(range(len(val_set)))
    else:
        train_idx, val_idx = split_by_object(dataset, tcfg.val_fraction, tcfg.seed, tcfg.val_objects or None)
        val_set = MapPairDataset(dataset.files, num_points=mcfg.num_points, seed=tcfg.seed, train=False)
    if len(val_idx) > tcfg.val_max_pairs:  # evenly spread over categories and tasks
        val_idx = [val_idx[round(i * (len(val_idx) - 1) / (tcfg.val_max_pairs - 1))] for i in range(tcfg.val_max_pairs)] \
            if tcfg.val_max_pairs > 1 else val_idx[:1]
    if not train_idx:
        raise CmtError("no training pairs left after holding out validation objects; lower train.val_fraction")

    if text_encoder is None and mcfg.ablation.use_text:
        text_encoder = build_text_encoder(mcfg.text, device="cpu", cache_dir=out / "text_cache")
    if loaded is not None:
        model = loaded.model
        if text_encoder is not None:
            model.text_encoder = text_encoder
    else:
        model = CascadedTransferModel(mcfg, text_encoder=text_encoder).to(dev)
    optimizer = make_optimizer(model, tcfg.lr)
    if loaded is not None:
        state = loaded.training_state()
        if "optimizer" in state:
            optimizer.load_state_dict(state["optimizer"])
        rng = state.get("rng_by_rank", {}).get(str(info.rank))
        if rng:
            _set_rng_state(rng)

    net: torch.nn.Module = model
    if info.world_size > 1:
        net = torch.nn.parallel.DistributedDataParallel(model, device_ids=[dev.index] if dev.type == "cuda" else None)

    if info.is_main:
        out.mkdir(parents=True, exist_ok=True)
        (out / "run_config.json").write_text(
            json.dumps({"model": mcfg.to_dict(), "train": dataclasses.asdict(tcfg)}, indent=2), encoding="utf-8"
        )
    metrics_path = out / "metrics.jsonl"

    def record(entry: dict[str, Any]) -> None:
        if info.is_main:
            with open(metrics_path, "a", encoding="utf-8") as fh:
                fh.write(json.dumps(entry) + "\n")

    result = TrainResult(step=start_step)

    def run_validation(step: int) -> None:
        if info.is_main and val_idx:
            t0 = time.perf_counter()
            ious: list[float] = []
            err = validate(model, val_set, val_idx, batch_size=tcfg.batch_size, sampler_steps=tcfg.val_sampler_steps,
                           seed=tcfg.seed, ious=ious)
            iou = sum(ious) / len(ious)
            entry = {"step": step, "val_contact_error": err, "val_contact_iou": iou, "val_pairs": len(val_idx),
                     "seconds": time.perf_counter() - t0}
            result.validation.append({"step": step, "val_contact_error": err, "val_contact_iou": iou})
            record(entry)
            say(f"step {step}: validation contact error {err:.4f}, contact IoU {iou:.3f} on {len(val_idx)} pairs")
        _barrier(info)

    def checkpoint(step: int) -> None:
        rng = _rng_state()
        gathered: list[Any] = [rng]
        if info.world_size > 1:
            gathered = [None] * info.world_size
            dist.all_gather_object(gathered, rng)
        if info.is_main:
            name = f"step-{step:08d}"
            path = save_checkpoint(
                ckdir / name, model, step=step, optimizer=optimizer, train_config=dataclasses.asdict(tcfg),
                extra_state={"rng_by_rank": {str(r): s for r, s in enumerate(gathered)}, "world_size": info.world_size},
            )
            write_latest(ckdir, name)
            _prune(ckdir, tcfg.keep_checkpoints)
            result.checkpoint = path
        _barrier(info)

    if start_step == 0 and tcfg.val_at_start:
        run_validation(0)

    step = start_step
    batches = _batches_forever(dataset, train_idx, tcfg, info, start_step)
    bar = _progress(tcfg.max_steps, start_step, progress and info.is_main)
    window: dict[str, list[float]] = {}
    last_saved = start_step if loaded is not None else -1
    model.train()
    try:
        while step < tcfg.max_steps:
            batch = next(batches)
            text = model.encode_text(batch["task_text"]) if mcfg.ablation.use_text else None
            terms = net(batch, text)
            optimizer.zero_grad(set_to_none=True)
            terms["total"].backward()
            if tcfg.grad_clip > 0:
                torch.nn.utils.clip_grad_norm_(model.parameters(), tcfg.grad_clip)
            optimizer.step()
            step += 1
            for k, v in terms.items():
                window.setdefault(k, []).append(float(v.detach()))
            if not math.isfinite(window["total"][-1]):
                raise CmtError(f"training diverged at step {step} (loss {window['total'][-1]}); lower train.lr")
            bar.update(1)
            if step % tcfg.log_every == 0 or step == tcfg.max_steps:
                means = {k: sum(v) / len(v) for k, v in window.items()}
                bar.set_postfix({k: f"{v:.3f}" for k, v in means.items()}, refresh=False)
                record({"step": step, **{f"loss/{k}": v for k, v in means.items()}})
                window = {}
            if step % tcfg.val_every == 0 or step == tcfg.max_steps:
                run_validation(step)
            if step % tcfg.checkpoint_every == 0 or step == tcfg.max_steps:
                checkpoint(step)
                last_saved = step
    except KeyboardInterrupt:
        result.interrupted = True
        if step != last_saved and info.world_size == 1:
            checkpoint(step)
            say(f"interrupted at step {step}; checkpoint written, continue with --resume")
    finally:
        bar.close()
    result.step = step
    if result.checkpoint is None and ckdir.exists():
        try:
            result.checkpoint = resolve_checkpoint(out)
        except CheckpointError:
            pass
    return result


def cleanup_distributed() -> None:
    """Leave the process group (torchrun runs)."""
    if dist.is_initialized():
        dist.destroy_process_group()
