"""Settings of one end-to-end transfer (template grasp → grasps of any hand on a new object)."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Literal

from ..metrics import MAX_PENETRATION_MM, MIN_CONTACT_PARTS
from ..recovery.config import RecoveryConfig
from ..robust_filter import FilterConfig

#: the fewest target points the pipeline accepts: below this the point-set backbone's
#: neighbourhoods are empty and the maps meaningless
MIN_TARGET_POINTS = 256

#: recovery settings of the pipeline: fewer restarts than :class:`RecoveryConfig`'s default
#: (8), because the transferred maps already fix where each part goes. Measured on 16
#: ShadowHand demo grasps (one thread): 2 restarts 1.18 s per grasp, mean energy 0.908;
#: 4 restarts 1.89 s, 0.889 (``benchmarks/bench_transfer.py``, figures in the README)
PIPELINE_RECOVERY = RecoveryConfig(steps=200, restarts=2)


@dataclass(frozen=True)
class TransferConfig:
    """How :class:`~cmt_core.transfer.TransferPipeline` samples, filters and recovers.

    ``num_points``: N, points on the template and the target (default: the model's own
    ``num_points``). ``sampler``: "ddim" (``steps`` default 50) or "ddpm" (default T, the
    paper's ancestral sampler). ``batch_size``: maps sampled at once (memory bound).
    """

    num: int = 8  #: grasps to produce
    sampler: Literal["ddim", "ddpm"] = "ddim"
    steps: int | None = None
    eta: float = 0.0
    num_points: int | None = None
    batch_size: int = 16
    use_filter: bool = True
    filter: FilterConfig = field(default_factory=FilterConfig)
    recovery: RecoveryConfig = PIPELINE_RECOVERY
    seed: int = 0
    #: voxels along the longest side of the target's signed-distance grid (recovery and
    #: metrics); 64 builds in a quarter of the time of 96 on a CPU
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
        if self.num < 1:
            raise ValueError(f"num must be at least 1, got {self.num}")
        if self.sampler not in ("ddim", "ddpm"):
            raise ValueError(f"sampler must be 'ddim' or 'ddpm', got {self.sampler!r}")
        if self.steps is not None and self.steps < 1:
            raise ValueError(f"steps must be positive, got {self.steps}")
        if self.align not in ("auto", "none"):
            raise ValueError(f"align must be 'auto' or 'none' (or pass a matrix to run()), got {self.align!r}")
        if self.batch_size < 1:
            raise ValueError(f"batch_size must be at least 1, got {self.batch_size}")
        if self.num_points is not None and self.num_points < MIN_TARGET_POINTS:
            raise ValueError(f"num_points must be at least {MIN_TARGET_POINTS}, got {self.num_points}")

    def with_recovery(self, **changes) -> "TransferConfig":
        """A copy whose recovery settings have ``changes`` applied."""
        return replace(self, recovery=replace(self.recovery, **changes))
