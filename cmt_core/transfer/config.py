"""Settings of one end-to-end transfer (template grasp → grasps of any hand on a new object)."""

from __future__ import annotations

import dataclasses
import sys
import warnings
from dataclasses import dataclass, field, replace
from typing import Literal

from ..metrics import MAX_PENETRATION_MM, MIN_CONTACT_PARTS
from ..recovery.config import RecoveryConfig
from ..robust_filter import FilterConfig

#: the fewest target points the pipeline accepts: below this the point-set backbone's
#: neighbourhoods are empty and the maps meaningless
MIN_TARGET_POINTS = 256

#: recovery settings of the pipeline: the physics energy, a few restarts per map sample
PIPELINE_RECOVERY = RecoveryConfig.preset("physics", steps=200, restarts=3)
#: the paper's recovery: its energy, two restarts of one map sample chosen by energy
PAPER_RECOVERY = RecoveryConfig.preset("paper", steps=200, restarts=2)
#: "sim" ranks as "physics" does, then simulates the best candidates (:mod:`.sim_check`)
SELECTION_RULES = ("learned", "physics", "energy", "sim")


@dataclass(frozen=True)
class SimCheck:
    """How ``selection="sim"`` checks candidates (:mod:`cmt_core.transfer.sim_check`)."""

    #: best-scoring candidates of each grasp simulated (at most K)
    candidates: int = 3
    #: protocol trials per checked candidate
    trials: int = 3
    #: simulator of the check (None: the best available, as ``--simulate`` picks)
    simulator: str | None = None
    protocol: str = "lift"

    def __post_init__(self) -> None:
        if self.candidates < 1:
            raise ValueError(f"the simulation check needs at least 1 candidate per grasp, got {self.candidates}")
        if self.trials < 1:
            raise ValueError(f"the simulation check needs at least 1 trial, got {self.trials}")

    def to_dict(self) -> dict:
        return {"candidates": self.candidates, "trials": self.trials, "simulator": self.simulator,
                "protocol": self.protocol}


@dataclass(frozen=True)
class TransferConfig:
    """How :class:`~cmt_core.transfer.TransferPipeline` samples, filters and recovers.

    ``num_points``: N, points on the template and the target (default: the model's own
    ``num_points``). ``sampler``: "ddim" (``sampler_steps`` default 50) or "ddpm" (default T,
    the paper's ancestral sampler); the recovery's steps are ``recovery.steps``.
    ``batch_size``: maps sampled at once (memory bound). How many grasps a run returns is the
    request's ``num`` (:class:`~cmt_core.transfer.TransferRequest`), not a setting here;
    ``num`` is still read for older callers, with a :class:`DeprecationWarning`, and only
    when the request gives none.
    """

    #: deprecated: pass ``num`` on the request; used only when the request gives none
    num: int | None = None
    #: map samples drawn per returned grasp; with ``recovery.restarts`` restarts each, a
    #: returned grasp is the best of samples × restarts candidates by ``selection``
    samples_per_grasp: int = 2
    #: how candidates are ranked (:func:`cmt_core.recovery.score.selection_score`):
    #: "learned" (the penetration gate, then the hand's fitted selection model,
    #: :mod:`cmt_core.recovery.selection_model`; "physics" for a hand without one),
    #: "physics" (the gate, then the recovery energy), "energy" (the energy alone), or "sim":
    #: "physics", then a short simulation of each grasp's best candidates picks the one held
    #: most (``sim_check``; a user option that spends simulation time)
    selection: Literal["physics", "learned", "energy", "sim"] = "learned"
    #: how the "sim" selection checks candidates
    sim_check: SimCheck = field(default_factory=SimCheck)
    sampler: Literal["ddim", "ddpm"] = "ddim"
    #: denoising steps of the sampler (None: its default)
    sampler_steps: int | None = None
    eta: float = 0.0
    num_points: int | None = None
    batch_size: int = 16
    use_filter: bool = True
    filter: FilterConfig = field(default_factory=FilterConfig)
    recovery: RecoveryConfig = PIPELINE_RECOVERY
    seed: int = 0
    #: voxels along the longest side of the target's signed-distance grid (recovery and
    #: metrics); coarser than the objects' default grid, which takes longer to build
    sdf_resolution: int = 64
    #: recovered grasps penetrating deeper than this (mm) are flagged ``ok: false``
    max_penetration_mm: float = MAX_PENETRATION_MM
    #: without a simulator, ``ok`` also needs this many canonical parts within 2 mm of the
    #: surface (:func:`~cmt_core.metrics.grasp_ok`); with one, its success verdict
    min_contact_parts: int = MIN_CONTACT_PARTS
    #: frame alignment of the target to the template (:mod:`cmt_core.objects.align`):
    #: "auto" estimates it (the file's own frame is kept when it fits as well), "none" trusts
    #: that the target is in the template's frame already
    align: Literal["auto", "none"] = "auto"

    def __post_init__(self) -> None:
        if self.num is not None:
            if self.num < 1:
                raise ValueError(f"num must be at least 1, got {self.num}")
            warnings.warn("TransferConfig.num is deprecated: pass num on the request (TransferRequest(..., num=N) "
                          "or pipe.run(..., num=N)); the request's num wins when both are given",
                          DeprecationWarning, stacklevel=_caller_level())
        if self.sampler not in ("ddim", "ddpm"):
            raise ValueError(f"sampler must be 'ddim' or 'ddpm', got {self.sampler!r}")
        if self.sampler_steps is not None and self.sampler_steps < 1:
            raise ValueError(f"sampler_steps must be positive, got {self.sampler_steps}")
        if self.align not in ("auto", "none"):
            raise ValueError(f"align must be 'auto' or 'none' (or pass a matrix to run()), got {self.align!r}")
        if self.samples_per_grasp < 1:
            raise ValueError(f"samples_per_grasp must be at least 1, got {self.samples_per_grasp}")
        if self.selection not in SELECTION_RULES:
            raise ValueError(f"selection must be one of {', '.join(SELECTION_RULES)}, got {self.selection!r}")
        if self.batch_size < 1:
            raise ValueError(f"batch_size must be at least 1, got {self.batch_size}")
        if self.num_points is not None and self.num_points < MIN_TARGET_POINTS:
            raise ValueError(f"num_points must be at least {MIN_TARGET_POINTS}, got {self.num_points}")

    @property
    def steps(self) -> int | None:
        """The older name of :attr:`sampler_steps`."""
        return self.sampler_steps

    @property
    def score_rule(self) -> str:
        """The rule of :func:`~cmt_core.recovery.score.selection_score` that ranks candidates
        (``"sim"`` ranks as ``"physics"`` before its check)."""
        return "physics" if self.selection == "sim" else self.selection

    @property
    def candidates_per_grasp(self) -> int:
        """K: candidates recovered and ranked per returned grasp (samples × restarts)."""
        return self.samples_per_grasp * self.recovery.restarts

    @classmethod
    def paper(cls, **changes) -> "TransferConfig":
        """The paper's design of the recovery stage: its energy, one map sample per grasp,
        two restarts chosen by energy (an ablation of the default)."""
        return replace(cls(recovery=PAPER_RECOVERY, samples_per_grasp=1, selection="energy"), **changes)

    def with_recovery(self, **changes) -> "TransferConfig":
        """A copy whose recovery settings have ``changes`` applied."""
        return replace(self, recovery=replace(self.recovery, **changes))


def _caller_level() -> int:
    """The ``stacklevel`` of the first frame outside this module and :mod:`dataclasses`
    (``__post_init__``, the generated ``__init__``, its wrapper, ``replace``), so that a
    warning names the line that built the config."""
    def inside(code) -> bool:
        return code.co_filename in (__file__, dataclasses.__file__) or (
            code.co_filename == "<string>" and code.co_name == "__init__")  # the generated __init__

    frame, level = sys._getframe(1), 1
    while frame is not None and inside(frame.f_code):
        frame, level = frame.f_back, level + 1
    return level


def _accept_older_names(init):
    """``TransferConfig(steps=S)``, the older name of ``sampler_steps``, still reads."""

    def __init__(self, *args, steps: int | None = None, **kwargs):
        if steps is not None:
            if kwargs.get("sampler_steps") not in (None, steps):
                raise ValueError("give sampler_steps, not both it and its older name steps")
            kwargs["sampler_steps"] = steps
        init(self, *args, **kwargs)

    __init__.__doc__ = init.__doc__
    return __init__


TransferConfig.__init__ = _accept_older_names(TransferConfig.__init__)  # type: ignore[method-assign]
