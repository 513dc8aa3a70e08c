"""Checkpoints of the transfer model: save atomically, load or refuse with a clear message.

A checkpoint is a directory::

    model.safetensors   the weights (safetensors; metadata: format, step)
    config.json         {"format", "version", "step", "model": ModelConfig, "train": {...},
                         "weights_sha256"}
    training_state.pt   optional: optimizer state, RNG states, step (torch.save, tensors only)

Every file is written to a temporary name and moved into place with ``os.replace``; the
directory itself is assembled under a temporary name and renamed, so a reader never sees a
half-written checkpoint. ``config.json`` records the SHA-256 of the weights, so a truncated
or altered weights file is detected and refused.

A training run keeps its checkpoints as ``OUT/checkpoints/step-XXXXXXXX/`` and names the
newest in ``OUT/checkpoints/latest`` (a one-line text file, replaced atomically).
:func:`load_checkpoint` accepts a checkpoint directory or such a training output directory.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import torch

from ..errors import CheckpointError
from ..io import atomic_directory, atomic_write, atomic_write_bytes
from .config import CONFIG, WEIGHTS, ModelConfig
from .model import CascadedTransferModel
from .text import TextEncoderLike

FORMAT = "cmt-diffusion-checkpoint"
VERSION = 1
STATE = "training_state.pt"
LATEST = "latest"
MAKE_ONE = "train one with `cmt train --data DIR --out OUT`"


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def save_checkpoint(
    directory: str | Path,
    model: CascadedTransferModel,
    *,
    step: int = 0,
    optimizer: torch.optim.Optimizer | None = None,
    train_config: Mapping[str, Any] | None = None,
    extra_state: Mapping[str, Any] | None = None,
) -> Path:
    """Write ``model`` (and optionally the optimizer and training state) to ``directory``.

    An existing checkpoint at ``directory`` is replaced only once the new one is complete.
    """
    from safetensors.torch import save

    directory = Path(directory)
    state = {k: v.detach().to("cpu").contiguous() for k, v in model.state_dict().items()}
    with atomic_directory(directory) as tmp:
        weights = atomic_write_bytes(tmp / WEIGHTS, save(state, metadata={"format": FORMAT, "step": str(step)}))
        meta = {
            "format": FORMAT,
            "version": VERSION,
            "step": int(step),
            "model": model.config.to_dict(),
            "train": dict(train_config or {}),
            "weights_sha256": _sha256(weights),
        }
        atomic_write_bytes(tmp / CONFIG, json.dumps(meta, indent=2).encode("utf-8"), fsync=True)
        if optimizer is not None or extra_state:
            blob: dict[str, Any] = {"step": int(step)}
            if optimizer is not None:
                blob["optimizer"] = optimizer.state_dict()
            blob.update(extra_state or {})
            atomic_write(tmp / STATE, lambda fh: torch.save(blob, fh))
    return directory


def resolve_checkpoint(path: str | Path) -> Path:
    """The checkpoint directory ``path`` names (itself, or the newest of a training run)."""
    path = Path(path)
    if (path / WEIGHTS).is_file() or _is_checkpoint_config(path / CONFIG):
        return path
    for ckdir in (path / "checkpoints", path):
        latest = ckdir / LATEST
        if latest.is_file():
            name = latest.read_text(encoding="utf-8").strip()
            if name and (ckdir / name).is_dir():
                return ckdir / name
        steps = sorted(p for p in ckdir.glob("step-*") if p.is_dir() and (p / CONFIG).is_file()) if ckdir.is_dir() else []
        if steps:
            return steps[-1]
    if not path.exists():
        raise CheckpointError(f"no checkpoint at {str(path)!r}; {MAKE_ONE}")
    raise CheckpointError(f"{str(path)!r} holds no cmt diffusion checkpoint ({CONFIG} + {WEIGHTS}); {MAKE_ONE}")


def _is_checkpoint_config(path: Path) -> bool:
    if not path.is_file():
        return False
    try:
        return json.loads(path.read_text(encoding="utf-8")).get("format") == FORMAT
    except (OSError, UnicodeDecodeError, ValueError, AttributeError):
        return True  # a damaged checkpoint config: let the reader say it is corrupt


def read_checkpoint_config(path: str | Path) -> dict[str, Any]:
    """The parsed ``config.json`` of a checkpoint, checked for format and version."""
    directory = resolve_checkpoint(path)
    cfg_path = directory / CONFIG
    if not cfg_path.is_file():
        raise CheckpointError(f"checkpoint {str(directory)!r} has no {CONFIG}; it is incomplete. {MAKE_ONE}")
    try:
        meta = json.loads(cfg_path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise CheckpointError(f"{str(cfg_path)!r} is corrupt ({exc}); delete the checkpoint and {MAKE_ONE}") from exc
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise CheckpointError(f"{str(directory)!r} is not a cmt diffusion checkpoint (format {meta.get('format') if isinstance(meta, dict) else None!r}); {MAKE_ONE}")
    if meta.get("version") != VERSION:
        raise CheckpointError(
            f"checkpoint {str(directory)!r} has format version {meta.get('version')!r}, this cmt reads "
            f"version {VERSION}; retrain with this version ({MAKE_ONE})"
        )
    return meta


@dataclass
class Checkpoint:
    """A loaded checkpoint: the model, the step it was saved at, and where it came from."""

    model: CascadedTransferModel
    step: int
    path: Path
    train_config: dict[str, Any] = field(default_factory=dict)

    def training_state(self) -> dict[str, Any]:
        """Optimizer and RNG state saved with the weights (empty if there is none)."""
        state_path = self.path / STATE
        if not state_path.is_file():
            return {}
        try:
            state = torch.load(state_path, map_location="cpu", weights_only=True)
        except Exception as exc:  # torch raises several types for a damaged pickle
            raise CheckpointError(
                f"{str(state_path)!r} is corrupt ({type(exc).__name__}: {exc}); resume from an earlier "
                f"checkpoint in {str(self.path.parent)!r} or start again without --resume"
            ) from exc
        if not isinstance(state, dict) or state.get("step") != self.step:
            raise CheckpointError(
                f"{str(state_path)!r} belongs to step {state.get('step') if isinstance(state, dict) else '?'}, "
                f"the weights to step {self.step}; the checkpoint is inconsistent. Resume from another one "
                "or start again without --resume"
            )
        return state


def upgrade_model_dict(model: dict) -> dict:
    """A saved model config from before a design switch was trained without it: say so
    explicitly, so that the new defaults do not apply (no correspondence prior, epsilon
    prediction, unweighted diffusion loss, no residual prior)."""
    if not isinstance(model, dict):
        return model
    if "prior" not in model and "prediction" not in model:
        model = {**model, "prior": {"enabled": False}, "prediction": "epsilon"}
    if "contact_weight" not in model:
        model = {**model, "contact_weight": 0.0}
    prior = model.get("prior")
    if isinstance(prior, dict) and "residual" not in prior:
        model = {**model, "prior": {**prior, "residual": False}}
    return model


def load_checkpoint(
    path: str | Path,
    *,
    map_location: str | torch.device = "cpu",
    expected_config: ModelConfig | None = None,
    text_encoder: TextEncoderLike | None = None,
) -> Checkpoint:
    """Load a checkpoint directory (or the newest checkpoint of a training output directory).

    Raises :class:`~cmt_core.errors.CheckpointError`, saying what to do, when the files are
    missing, corrupt (hash, parse or safetensors errors), of another format version, when
    the weights do not match the saved configuration, or when ``expected_config`` is given
    and differs from it.
    """
    from safetensors import SafetensorError
    from safetensors.torch import load_file

    directory = resolve_checkpoint(path)
    meta = read_checkpoint_config(directory)
    try:
        config = ModelConfig.from_dict(upgrade_model_dict(meta["model"]))
    except (KeyError, TypeError, ValueError) as exc:
        raise CheckpointError(f"checkpoint {str(directory)!r} has an invalid model config ({exc}); {MAKE_ONE}") from exc
    if expected_config is not None and config != expected_config:
        diff = _config_diff(expected_config.to_dict(), config.to_dict())
        raise CheckpointError(
            f"checkpoint {str(directory)!r} was made with a different model config ({diff}); "
            "use the config it was trained with, or a new --out directory to train afresh"
        )
    weights = directory / WEIGHTS
    if not weights.is_file():
        raise CheckpointError(f"checkpoint {str(directory)!r} has no {WEIGHTS}; it is incomplete. {MAKE_ONE}")
    digest = _sha256(weights)
    if meta.get("weights_sha256") != digest:
        raise CheckpointError(
            f"{str(weights)!r} is corrupt: its SHA-256 does not match {CONFIG} (truncated or altered "
            f"file). Use another checkpoint or {MAKE_ONE}"
        )
    try:
        state = load_file(str(weights), device=str(map_location))
    except (SafetensorError, OSError, ValueError, RuntimeError) as exc:
        raise CheckpointError(f"{str(weights)!r} is corrupt ({exc}); {MAKE_ONE}") from exc
    model = CascadedTransferModel(config, text_encoder=text_encoder)
    expected = model.state_dict()
    missing = sorted(set(expected) - set(state))
    unexpected = sorted(set(state) - set(expected))
    wrong = sorted(k for k in set(expected) & set(state) if tuple(expected[k].shape) != tuple(state[k].shape))
    if missing or unexpected or wrong:
        parts = []
        if missing:
            parts.append(f"missing {missing[:3]}{'...' if len(missing) > 3 else ''}")
        if unexpected:
            parts.append(f"unexpected {unexpected[:3]}{'...' if len(unexpected) > 3 else ''}")
        if wrong:
            parts.append(f"wrong shape {wrong[:3]}{'...' if len(wrong) > 3 else ''}")
        raise CheckpointError(
            f"weights in {str(directory)!r} do not match its model config ({'; '.join(parts)}); the "
            f"checkpoint is mismatched. {MAKE_ONE}"
        )
    model.load_state_dict(state)
    model.to(map_location)
    return Checkpoint(model=model, step=int(meta.get("step", 0)), path=directory, train_config=dict(meta.get("train") or {}))


def _config_diff(a: Mapping[str, Any], b: Mapping[str, Any], prefix: str = "") -> str:
    diffs = []
    for key in sorted(set(a) | set(b)):
        va, vb = a.get(key), b.get(key)
        if isinstance(va, Mapping) and isinstance(vb, Mapping):
            inner = _config_diff(va, vb, f"{prefix}{key}.")
            if inner:
                diffs.append(inner)
        elif va != vb:
            diffs.append(f"{prefix}{key}: given {va!r}, checkpoint {vb!r}")
    return "; ".join(diffs[:4])


def write_latest(checkpoints_dir: str | Path, name: str) -> None:
    """Point ``checkpoints_dir/latest`` at checkpoint ``name`` (atomic)."""
    atomic_write_bytes(Path(checkpoints_dir) / LATEST, (name + "\n").encode("utf-8"), fsync=True)
