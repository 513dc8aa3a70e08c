"""Simulated grasp evaluation shared by every simulator backend (docs/simulation.md).

- :mod:`.base`: the :class:`Simulator` interface and the :class:`GraspSimulator` batch loop;
- :mod:`.result`: :class:`GraspResult` (JSON-ready) and :func:`summarize`;
- :mod:`.protocols`: ``lift`` (paper A.4) and ``six_directions`` (DexGraspNet), seeded;
- :mod:`.physics`: object mass and friction, and the named presets (``cmt``, ``dexgraspnet``, ...);
- :mod:`.pieces`: objects given as convex pieces; :mod:`.agreement`: geometry vs physics verdicts;
- :mod:`.squeeze`: the pre-grasp squeeze (5 mm selection, 2 mm push, one gradient step);
- :mod:`.object_geometry`: mesh validation, distances, penetration and coverage;
- :mod:`.parallel`: chunked and multi-process evaluation.

Reference box pinches for checking a simulator are test helpers: :mod:`cmt_core.testing.pinch`.

The backends are plugins: ``sapien`` (PhysX) and ``geometry`` (force closure), in
``cmt_plugins.simulators``.
"""

from .base import DEFAULT_MAX_PENETRATION, GraspSimulator, Simulator
from .physics import PRESET_NAMES, PRESETS, ObjectPhysics, Preset, get_preset, load_protocol_config
from .protocols import PROTOCOL_NAMES, LiftProtocol, SixDirectionsProtocol, get_protocol, trial_rotations
from .result import GraspResult, summarize

__all__ = [
    "DEFAULT_MAX_PENETRATION",
    "GraspResult",
    "GraspSimulator",
    "LiftProtocol",
    "ObjectPhysics",
    "PRESETS",
    "PRESET_NAMES",
    "Preset",
    "get_preset",
    "load_protocol_config",
    "PROTOCOL_NAMES",
    "Simulator",
    "SixDirectionsProtocol",
    "get_protocol",
    "summarize",
    "trial_rotations",
]
