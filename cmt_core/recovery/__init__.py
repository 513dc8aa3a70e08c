"""Grasp recovery from maps (docs/recovery.md) and a constructive grasp for any hand."""

from .config import EnergyWeights, RecoveryConfig
from .constructive import close_fingers, constructive_grasp, place_palm
from .recover import GraspRecovery, RecoveryResult
from .targets import RecoveryTargets, remap_parts

__all__ = [
    "EnergyWeights",
    "GraspRecovery",
    "RecoveryConfig",
    "RecoveryResult",
    "RecoveryTargets",
    "close_fingers",
    "constructive_grasp",
    "place_palm",
    "remap_parts",
]
