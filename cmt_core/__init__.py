"""cmt: contact map transfer for dexterous grasping, for any hand.

The public API is re-exported here; heavy submodules (diffusion, simulators) are imported
lazily by the functions that need them.
"""

from .errors import (
    CheckpointError,
    CmtError,
    DescriptionError,
    GraspFileError,
    JointLimitError,
    MeshError,
    MissingDependencyError,
    PluginError,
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
    "DescriptionError",
    "GraspFileError",
    "HandModel",
    "HandSpec",
    "HandState",
    "JointLimitError",
    "MeshError",
    "MissingDependencyError",
    "NUM_PARTS",
    "PART_NAMES",
    "PalmFrame",
    "PluginError",
    "SimulatorSpec",
    "UnknownHandError",
    "UnknownSimulatorError",
    "build_registry",
    "hookimpl",
]
