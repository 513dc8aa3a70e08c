"""Dataset profiles: what a ``cmt data build`` covers and how hard it works on each grasp.

A profile is stored in the folder's ``dataset.json`` (:meth:`DatasetProfile.describe`) and
read back from it (:func:`profile_from_dict`), so a later build, a merge or the benchmark
sees the settings the folder was built with.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

from ..synthesis import SynthesisConfig
from ..synthesis.errors import DatasetError


@dataclass(frozen=True)
class DatasetProfile:
    """What a build covers and how hard it works on each grasp."""

    name: str
    categories: tuple[str, ...] | None  #: None: all 24 generated categories
    targets: int  #: target instances per category (generator seeds 1..targets)
    tasks: int | None  #: tasks per category (table order); None: all
    grasps: int  #: template grasps per (category, task, hand)
    num_points: int  #: N, points per cloud (paper: 2048)
    synthesis: SynthesisConfig  #: template synthesis (and fallback target synthesis)
    refine_steps: int  #: optimisation steps when carrying a grasp to a target
    refine_copies: int  #: restarts per carried grasp
    template_seed: int = 0  #: the fixed template instance of every category
    #: Synthesise a fresh target grasp where no restart of a carried one is accepted. Such
    #: a grasp is no transfer and never enters a pair, so profiles for training skip it.
    fresh_fallback: bool = True

    def describe(self) -> dict:
        """JSON-ready form (``dataset.json``'s ``profile``); :func:`profile_from_dict` reverses it."""
        d = asdict(self)
        d["synthesis"] = synthesis_dict(self.synthesis)
        return d


def synthesis_dict(cfg: SynthesisConfig) -> dict:
    """A synthesis config as plain data, without its progress switch (not a setting of the data)."""
    d = asdict(cfg)
    d.pop("progress", None)
    return d


def synthesis_from_dict(d: dict) -> SynthesisConfig:
    """Inverse of :func:`synthesis_dict`."""
    from ..synthesis.config import AcceptanceConfig, AnnealingConfig, SynthesisWeights

    d = dict(d)
    d["weights"] = SynthesisWeights(**d["weights"])
    d["annealing"] = AnnealingConfig(**d["annealing"])
    d["acceptance"] = AcceptanceConfig(**d["acceptance"])
    return SynthesisConfig(**d)


def profile_from_dict(d: dict) -> DatasetProfile:
    """The profile stored by :meth:`DatasetProfile.describe` (older folders lack ``fresh_fallback``)."""
    return DatasetProfile(
        name=d["name"], categories=tuple(d["categories"]) if d["categories"] else None, targets=d["targets"],
        tasks=d["tasks"], grasps=d["grasps"], num_points=d["num_points"],
        synthesis=synthesis_from_dict(d["synthesis"]), refine_steps=d["refine_steps"],
        refine_copies=d["refine_copies"], template_seed=d["template_seed"],
        fresh_fallback=d.get("fresh_fallback", True),
    )


#: ``tiny``: seconds, for tests (2 categories × 2 instances × 1 task, N = 512).
#: ``default``: 24 categories × 2 tasks = 48 work items per hand, 4 instances each (template
#: + 3 targets), 3 template grasps per task, N = 2048 (``benchmarks/bench_synthesis.py``
#: times it). ``transfer``: the set the shipped model is trained on: 24 categories × 2
#: tasks, 12 targets, 3 template grasps found with more restarts (48 × up to 4 rounds), every
#: carried grasp refined from 6 restarts and no fresh fallback synthesis (its grasps would
#: not be paired). ``full``: for clusters (shard it).
PROFILES: dict[str, DatasetProfile] = {
    "tiny": DatasetProfile(
        name="tiny", categories=("cylinder_bottle", "hammer"), targets=1, tasks=1, grasps=2, num_points=512,
        synthesis=SynthesisConfig(steps=80, restarts=8, max_rounds=1, trials=3, object_points=512, hand_points=128,
                                  self_points=96, region_points=1024, grid_resolution=32),
        refine_steps=40, refine_copies=2,
    ),
    "default": DatasetProfile(
        name="default", categories=None, targets=3, tasks=2, grasps=3, num_points=2048,
        synthesis=SynthesisConfig(steps=200, restarts=12, max_rounds=2, trials=5),
        refine_steps=80, refine_copies=2,
    ),
    "transfer": DatasetProfile(
        name="transfer", categories=None, targets=12, tasks=2, grasps=3, num_points=2048,
        synthesis=SynthesisConfig(steps=200, restarts=48, max_rounds=4, trials=5),
        refine_steps=100, refine_copies=6, fresh_fallback=False,
    ),
    "full": DatasetProfile(
        name="full", categories=None, targets=20, tasks=None, grasps=16, num_points=2048,
        synthesis=SynthesisConfig(steps=300, restarts=48, max_rounds=3),
        refine_steps=150, refine_copies=4,
    ),
}


def get_profile(name: str) -> DatasetProfile:
    """The named profile of :data:`PROFILES` (:class:`DatasetError` naming the others if unknown)."""
    try:
        return PROFILES[name]
    except KeyError:
        raise DatasetError(f"unknown dataset profile {name!r}; choose one of {', '.join(PROFILES)}") from None
