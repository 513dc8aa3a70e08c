"""Analytical grasp synthesis (DexGraspNet-style energy) for any hand, optionally for a task.

See :mod:`cmt_core.synthesis.energy` for the energy and its constants,
:mod:`cmt_core.synthesis.synthesize` for the optimiser; grasps of a labelled object for a
task are :mod:`cmt_core.data.task_synthesis` (it reads the task tables of :mod:`cmt_core.data`).
"""

from .config import AcceptanceConfig, AnnealingConfig, SynthesisConfig, SynthesisWeights
from .contacts import contact_candidates, contact_parts
from .energy import SynthesisEnergy, SynthesisTerms, force_closure
from .errors import DatasetError, SynthesisError
from .region import TaskRegion, approach_vector
from .self_collision import SelfCollision, self_collision_for
from .synthesize import GraspSynthesis, SynthesisResult

__all__ = [
    "AcceptanceConfig",
    "AnnealingConfig",
    "DatasetError",
    "GraspSynthesis",
    "SelfCollision",
    "SynthesisConfig",
    "SynthesisEnergy",
    "SynthesisError",
    "SynthesisResult",
    "SynthesisTerms",
    "SynthesisWeights",
    "TaskRegion",
    "approach_vector",
    "contact_candidates",
    "contact_parts",
    "force_closure",
    "self_collision_for",
]
