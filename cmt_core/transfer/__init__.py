"""End-to-end transfer: template grasp of any hand → grasps of any hand.

See :class:`TransferPipeline` and ``cmt transfer --help``.
"""

from .config import MIN_TARGET_POINTS, SimCheck, TransferConfig
from .model_store import (
    CHECKPOINT_ENV,
    SHIPPED_CHECKPOINT,
    DeviceUnavailableError,
    default_checkpoint,
    load_transfer_model,
    resolve_device,
)
from .pipeline import STAGES, TransferError, TransferPipeline, transfer
from .request import TransferRequest
from .result import TransferResult, summary_row
from .task_match import TaskMatch, TaskMatcher, TaskReadAsWarning, UnknownTaskWarning

__all__ = [
    "CHECKPOINT_ENV",
    "MIN_TARGET_POINTS",
    "SHIPPED_CHECKPOINT",
    "STAGES",
    "SimCheck",
    "DeviceUnavailableError",
    "TaskMatch",
    "TaskMatcher",
    "TaskReadAsWarning",
    "TransferConfig",
    "TransferError",
    "TransferPipeline",
    "TransferRequest",
    "TransferResult",
    "UnknownTaskWarning",
    "default_checkpoint",
    "load_transfer_model",
    "resolve_device",
    "summary_row",
    "transfer",
]
