"""cmt: contact map transfer for dexterous grasping, for any hand.

The public API is re-exported here; heavy submodules (diffusion, simulators) are imported
lazily by the functions that need them.
"""

from .errors import (
    CheckpointError,
    CmtError,
    DatasetError,
    DescriptionError,
    GraspFileError,
    JointLimitError,
    MeshError,
    MissingDependencyError,
    OutputError,
    PluginError,
    SynthesisError,
    UnknownHandError,
    UnknownSimulatorError,
)
from .hands.model import HandModel, HandState, PalmFrame
from .parts import NUM_PARTS, PART_NAMES
from .plugins import build_registry, hookimpl
from .specs import HandSpec, SimulatorSpec

__version__ = "0.1.0"

__all__ = [
    "CheckpointError",
    "CmtError",
    "DatasetError",
    "DescriptionError",
    "GraspFileError",
    "HandModel",
    "HandSpec",
    "HandState",
    "JointLimitError",
    "MeshError",
    "MissingDependencyError",
    "NUM_PARTS",
    "OutputError",
    "PART_NAMES",
    "PalmFrame",
    "PluginError",
    "SynthesisError",
    "TransferConfig",
    "TransferPipeline",
    "SimulatorSpec",
    "UnknownHandError",
    "UnknownSimulatorError",
    "build_registry",
    "hookimpl",
]


#: names resolved on first use, so that ``import cmt_core`` stays light
_LAZY = {"TransferPipeline": "cmt_core.transfer", "TransferConfig": "cmt_core.transfer"}


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'cmt_core' has no attribute {name!r}")
