"""What a benchmark run covers (``cmt bench --profile``), and how hard it works per grasp.

A profile fixes the categories (seen / unseen, paper A.4), the tasks and novel target
instances per category, the grasps per (method, object) cell, the simulator trials, the
settings of the analytical baseline and of the transfer (sampler and recovery), the
ground-truth dataset it builds (:class:`~cmt_core.data.profiles.DatasetProfile`), and a time
budget the run is expected to stay within (seconds of one process, all cells).

**Novel instances.** The shipped model is trained on target instances 1..3 of every seen
category (the ``default`` dataset profile; ``full`` uses 1..20); the benchmark's targets
are generator seeds ``first_target_seed`` onward (1000+), never seen in training. The
template is instance 0, as in training.

The stages' costs (transfer sampling and recovery, SAPIEN and geometry trials, the
analytical baseline, ground-truth data items) set each profile's ``budget_s``; their
measured seconds, and the wall time of the ``quick`` profile in one process and sharded
over two (``--shard 0/2`` and ``--shard 1/2`` in parallel, then ``cmt bench --merge``), are
in docs/performance.md. A run writes its own measured wall time in its report.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace

from ..data.profiles import DatasetProfile
from ..synthesis.config import SynthesisConfig

#: the template hand of the cross-embodiment table (and of the shipped model's data)
TEMPLATE_HAND = "shadowhand"


@dataclass(frozen=True)
class TransferSettings:
    """Sampling and recovery of the transfer methods (nn_transfer, ours_contact, ours)."""

    sampler_steps: int | None = None  #: DDIM steps (None: the sampler's default, 50)
    recovery_steps: int = 200  #: paper: ~200
    recovery_restarts: int = 3  #: the pipeline's default (restarts per map sample)
    samples_per_grasp: int = 2  #: the pipeline's default (map samples per returned grasp)
    num_points: int | None = None  #: points the model sees (None: the model's own)

    @property
    def candidates_per_grasp(self) -> int:
        """K, the selection budget every method gets: candidates per returned grasp."""
        return self.recovery_restarts * self.samples_per_grasp


@dataclass(frozen=True)
class BenchProfile:
    """One benchmark size: what it covers and how hard it works per grasp."""

    name: str
    seen: tuple[str, ...]  #: seen categories (Tables 1-3)
    unseen: tuple[str, ...]  #: unseen categories (Table 2)
    tasks: int  #: tasks per category (table order of :mod:`cmt_core.data.tasks`)
    targets: int  #: novel target instances per category
    grasps: int  #: grasps per (method, object, task) cell
    hands: tuple[str, ...]  #: hands of the per-embodiment tables (``--hands`` overrides)
    cross_hands: tuple[str, ...]  #: ShadowHand templates → these hands
    cross_objects: int  #: seen objects (first in category order) of the cross-embodiment table (0: none)
    real_objects: int  #: real YCB objects at most (0: none), from the covered categories
    lift_trials: int  #: lift protocol trials per grasp (paper: 10)
    protocols: tuple[str, ...]  #: simulator protocols; the first is the table's SR
    data: DatasetProfile  #: the ground-truth dataset the run builds
    analytical: SynthesisConfig  #: the analytical baseline's synthesis settings
    transfer: TransferSettings = field(default_factory=TransferSettings)
    ablation_objects: int = 0  #: seen objects per hand for Table 3 (0: all seen targets)
    first_target_seed: int = 1000  #: generator seed of the first novel target instance
    eval_points: int = 2048  #: object points of penetration / contact-error evaluation
    seed: int = 0  #: root of every per-cell seed
    bootstrap: int = 1000  #: bootstrap resamples of the mean confidence intervals
    budget_s: float = 900.0  #: expected wall time of one unsharded run (seconds)
    device: str = "cpu"

    @property
    def categories(self) -> tuple[str, ...]:
        return tuple(self.seen) + tuple(self.unseen)

    def describe(self) -> dict:
        d = asdict(self)
        d["data"] = self.data.describe()
        d["analytical"].pop("progress", None)
        return d

    def with_(self, **changes) -> "BenchProfile":
        return replace(self, **changes)


def _data(name: str, categories, targets: int, tasks: int, grasps: int, n: int, synth: SynthesisConfig,
          refine_steps: int, refine_copies: int) -> DatasetProfile:
    return DatasetProfile(name=f"bench-{name}", categories=tuple(categories), targets=targets, tasks=tasks, grasps=grasps,
                          num_points=n, synthesis=synth, refine_steps=refine_steps, refine_copies=refine_copies)


#: categories whose ShadowHand template synthesis keeps grasps at the quick settings
#: (docs/performance.md)
_QUICK_SEEN = ("cylinder_bottle", "hammer")
_QUICK_UNSEEN = ("knife",)
_QUICK_SYNTH = SynthesisConfig(steps=150, restarts=8, max_rounds=2, trials=3)

_SEEN16 = ("binoculars", "bottle", "camera", "cylinder_bottle", "eyeglasses", "frying_pan", "hammer", "light_bulb",
           "lotion_pump", "mouse", "mug", "pen", "phone", "power_drill", "screwdriver", "teapot")
_UNSEEN8 = ("bowl", "cup", "flashlight", "game_controller", "headphones", "knife", "trigger_sprayer", "wineglass")
_DEFAULT_SEEN = ("bottle", "hammer", "mug", "power_drill", "screwdriver", "teapot")
_DEFAULT_UNSEEN = ("bowl", "cup", "knife", "wineglass")

PROFILES: dict[str, BenchProfile] = {
    # ~15 min on 2 CPU cores (sized from the stage costs in docs/performance.md)
    "quick": BenchProfile(
        name="quick", seen=_QUICK_SEEN, unseen=_QUICK_UNSEEN, tasks=1, targets=1, grasps=2,
        hands=("shadowhand", "inspire", "mano"), cross_hands=("inspire", "mano"), cross_objects=1, real_objects=1,
        lift_trials=3, protocols=("lift", "six_directions"),
        data=_data("quick", _QUICK_SEEN + _QUICK_UNSEEN, 1, 1, 2, 1024, _QUICK_SYNTH, 60, 2),
        analytical=SynthesisConfig(steps=150, restarts=8, max_rounds=1, trials=3),
        transfer=TransferSettings(recovery_steps=200),
        eval_points=1024, budget_s=900.0,
    ),
    # the largest run that fits two CPU cores in about an hour (two shards): 24 grasps per
    # method and hand on seen categories (3 categories x 2 novel instances x 4 grasps)
    "cpu": BenchProfile(
        name="cpu", seen=_QUICK_SEEN + ("mug",), unseen=_QUICK_UNSEEN, tasks=1, targets=2, grasps=4,
        hands=("shadowhand", "inspire", "mano"), cross_hands=("inspire", "mano"), cross_objects=1, real_objects=0,
        lift_trials=3, protocols=("lift",),
        data=_data("cpu", _QUICK_SEEN + ("mug",) + _QUICK_UNSEEN, 2, 1, 3, 1024,
                   SynthesisConfig(steps=200, restarts=32, max_rounds=3, trials=3), 100, 6),
        analytical=SynthesisConfig(steps=150, restarts=8, max_rounds=1, trials=3),
        transfer=TransferSettings(recovery_steps=200),
        eval_points=1024, budget_s=2 * 3600.0,
    ),
    # a workstation afternoon (~4 h on 8 cores, sharded): 10 categories, all three hands
    "default": BenchProfile(
        name="default", seen=_DEFAULT_SEEN, unseen=_DEFAULT_UNSEEN, tasks=2, targets=3, grasps=5,
        hands=("shadowhand", "inspire", "mano"), cross_hands=("inspire", "mano"), cross_objects=12, real_objects=8,
        lift_trials=10, protocols=("lift", "six_directions"),
        data=_data("default", _DEFAULT_SEEN + _DEFAULT_UNSEEN, 3, 2, 5, 2048,
                   SynthesisConfig(steps=200, restarts=12, max_rounds=2, trials=5), 80, 2),
        analytical=SynthesisConfig(steps=200, restarts=16, max_rounds=1, trials=5),
        ablation_objects=12, budget_s=4 * 8 * 3600.0,
    ),
    # the paper's scale: 24 categories, every task, 10 novel instances, 5 grasps (GPU / cluster; shard it)
    "full": BenchProfile(
        name="full", seen=_SEEN16, unseen=_UNSEEN8, tasks=4, targets=10, grasps=5,
        hands=("shadowhand", "inspire", "mano"), cross_hands=("inspire", "mano"), cross_objects=96, real_objects=24,
        lift_trials=10, protocols=("lift", "six_directions"),
        data=_data("full", _SEEN16 + _UNSEEN8, 10, 4, 8, 2048,
                   SynthesisConfig(steps=300, restarts=32, max_rounds=3), 150, 4),
        analytical=SynthesisConfig(steps=300, restarts=32, max_rounds=1),
        budget_s=200 * 3600.0, device="cpu",
    ),
}


def get_profile(name: str) -> BenchProfile:
    from ..errors import CmtError

    try:
        return PROFILES[name]
    except KeyError:
        raise CmtError(f"unknown benchmark profile {name!r}; choose one of {', '.join(PROFILES)}") from None
