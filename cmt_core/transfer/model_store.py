"""Where the transfer model comes from: the shipped checkpoint, a user's, and the device.

The shipped checkpoint lives in ``cmt_core/assets/model/`` (``model.safetensors`` +
``config.json``, a few MB); ``scripts/train_shipped_model.sh`` regenerates it. A user's
checkpoint is chosen with ``--checkpoint DIR`` or the ``CMT_CHECKPOINT`` environment
variable (a checkpoint directory or a ``cmt train --out`` directory).
"""

from __future__ import annotations

import os
from pathlib import Path

import torch

from ..errors import CheckpointError, CmtError

#: folder of the checkpoint that ships with cmt
SHIPPED_CHECKPOINT = Path(__file__).resolve().parent.parent / "assets" / "model"
#: environment variable naming a checkpoint to use instead of the shipped one
CHECKPOINT_ENV = "CMT_CHECKPOINT"
REGENERATE = "bash scripts/train_shipped_model.sh"


class DeviceUnavailableError(CmtError):
    """A device was requested that this machine or torch build does not have."""


def resolve_device(device: str | torch.device | None) -> torch.device:
    """``device`` as a ``torch.device``, refusing (with the fix) one this machine lacks.

    ``None`` or ``"auto"``: CUDA when available, else CPU.
    """
    if device is None or str(device) == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        dev = torch.device(device)
    except (RuntimeError, TypeError) as exc:
        raise DeviceUnavailableError(f"unknown device {device!r}; use 'cpu', 'cuda', 'cuda:N' or 'auto'") from exc
    if dev.type == "cuda":
        if not torch.cuda.is_available():
            build = torch.version.cuda
            why = "this torch build has no CUDA support" if build is None else "no CUDA GPU is visible"
            raise DeviceUnavailableError(
                f"device {str(device)!r} requested, but {why} (torch {torch.__version__}); "
                "use --device cpu, or install a CUDA build of torch on a machine with an NVIDIA GPU"
            )
        if dev.index is not None and dev.index >= torch.cuda.device_count():
            raise DeviceUnavailableError(
                f"device {str(device)!r} requested, but only {torch.cuda.device_count()} CUDA device(s) exist"
            )
    elif dev.type == "mps" and not (hasattr(torch.backends, "mps") and torch.backends.mps.is_available()):
        raise DeviceUnavailableError(f"device {str(device)!r} requested, but MPS is not available; use --device cpu")
    return dev


def default_checkpoint() -> Path:
    """The checkpoint used when none is named: ``$CMT_CHECKPOINT`` or the shipped one."""
    env = os.environ.get(CHECKPOINT_ENV, "").strip()
    if env:
        return Path(env)
    return SHIPPED_CHECKPOINT


def load_transfer_model(checkpoint: str | Path | None = None, *, device: str | torch.device | None = "cpu"):
    """The :class:`~cmt_core.diffusion.CascadedTransferModel` of ``checkpoint`` on ``device``.

    Raises :class:`~cmt_core.errors.CheckpointError` (with the command that makes one) when
    the checkpoint is missing or corrupt.
    """
    from ..diffusion.checkpoint import load_checkpoint

    dev = resolve_device(device)
    path = Path(checkpoint) if checkpoint is not None else default_checkpoint()
    if checkpoint is None and path == SHIPPED_CHECKPOINT and not (path / "config.json").is_file():
        raise CheckpointError(
            f"the shipped transfer model is missing from {str(path)!r} (an incomplete install?); "
            f"regenerate it with `{REGENERATE}`, or pass --checkpoint DIR (or set {CHECKPOINT_ENV}) "
            "to a model trained with `cmt train --data DIR --out OUT`"
        )
    ckpt = load_checkpoint(path, map_location=dev)
    ckpt.model.eval()
    return ckpt
