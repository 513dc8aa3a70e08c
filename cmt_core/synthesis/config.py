"""Configuration of analytical grasp synthesis (the DexGraspNet-style energy, see
:mod:`cmt_core.synthesis.energy`).

Small frozen dataclasses, grouped by concern: the energy's weights, the annealing of the
contact re-selection, the filters a grasp must pass before the simulator sees it, and the
run itself. The defaults are the values the benchmarks and ``cmt synthesize`` use.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Literal

ContactRegion = Literal["distal_middle", "distal_middle_palm"]
PenetrationSDF = Literal["grid", "mesh"]


@dataclass(frozen=True)
class SynthesisWeights:
    """Weights of E = E_fc + Σ w_t E_t (distances in metres, as DexGraspNet).

    DexGraspNet (Wang et al. 2023) uses w_dis = 100, w_pen = 100, w_spen = 10, w_joints = 1
    with E_fc ∈ [0, ~4]. The two task terms share w_dis's scale: a contact 1 cm from the
    allowed surface costs as much as a contact 1 cm off the object.
    """

    force_closure: float = 1.0
    distance: float = 100.0  #: Σ |sdf(contact)|
    penetration: float = 100.0  #: object points in the hand + hand points in the object
    self_penetration: float = 50.0  #: hand points inside non-adjacent links (DexGraspNet: 10, on fewer points)
    joint_limits: float = 1.0
    part_pull: float = 100.0  #: contacts to the nearest allowed-part surface point
    part_avoid: float = 100.0  #: hand points closer than ``avoid_distance`` to disallowed parts


@dataclass(frozen=True)
class AnnealingConfig:
    """Contact re-selection by Metropolis–Hastings with a geometric temperature schedule.

    At every step each of the n contacts is re-drawn with ``switch_probability``; the
    proposal is accepted with probability min(1, exp(−ΔE/T_k)), ΔE the change of the
    contact-dependent terms at the current pose, and T_k = T_start·(T_end/T_start)^(k/(K'−1))
    over the K' = (1 − ``freeze_fraction``)·K steps that may switch; the rest keep the
    contacts fixed so the pose settles on them.

    DexGraspNet switches each contact with probability 0.5 per step over ~6000 steps. With
    the ~200 steps a CPU affords that rate keeps the pose chasing new contacts, and fewer
    grasps pass the filters; a low rate in the first half only lets the pose settle
    (docs/performance.md, measurements behind defaults).
    """

    temperature_start: float = 1.0
    temperature_end: float = 0.01
    switch_probability: float = 0.02
    freeze_fraction: float = 0.5


@dataclass(frozen=True)
class AcceptanceConfig:
    """Filters applied after optimisation, before the simulator (cheap, exact geometry)."""

    max_penetration: float = 0.004  #: m, deepest hand/object interpenetration (sim gate: 5 mm)
    max_contact_distance: float = 0.005  #: m, mean |sdf| of the n contact points
    max_self_penetration: float = 0.004  #: m
    #: task compliance: at least one allowed-part sample must reach this contact (the grasp
    #: touches the part) ...
    contact_threshold: float = 0.5
    #: ... and no disallowed-part sample may reach this one. Below 0.5 on purpose: the
    #: region samples are ~3 mm apart, and a check on other samples of the same surface
    #: (a fresh cloud) must still find contact < 0.5 on every disallowed point.
    disallowed_threshold: float = 0.4
    require_touch: bool = True


@dataclass(frozen=True)
class SynthesisConfig:
    """One synthesis run: ``restarts`` grasps optimised together for ``steps`` steps,
    repeated for up to ``max_rounds`` rounds until enough grasps pass the simulator."""

    steps: int = 200
    restarts: int = 32  #: B, grasps optimised in one batch (each one attempt)
    max_rounds: int = 3
    contacts: int = 4  #: n, contact points per grasp
    #: after the annealed run, the contacts become each touching part's candidate nearest the
    #: object and the pose settles on them for this many steps (half step sizes, no switches):
    #: contacts drawn at random stay put through most of the run, and on a link that meets a
    #: convex object along one line (a flat phalanx) most drawn points can never touch it
    settle_steps: int = 50
    contact_region: ContactRegion = "distal_middle"
    #: Adam steps per parameter group; decayed by ``lr_decay`` over the run (cosine)
    lr_translation: float = 2e-3  #: m
    lr_rotation: float = 1e-2  #: 6D rotation entries
    lr_joints: float = 3e-2  #: rad
    lr_decay: float = 0.3  #: final lr = lr·lr_decay
    #: initialisation: palm facing a random allowed surface point, from the task's
    #: approach side when given, slid in until ``init_clearance`` before first touch
    init_clearance: float = 0.01  #: m
    init_approach_noise: float = 0.35  #: std (rad) of the approach direction about its mean
    #: joints start at open + U(0, this)·(upper − open). 0: the open pose, so the slide-in
    #: stops at the palm, not at pre-curled fingertips (more grasps pass; docs/performance.md)
    init_joint_close: float = 0.0
    #: geometry sampled for the energy
    object_points: int = 1024  #: object surface samples tested against the hand (E_pen)
    hand_points: int = 256  #: hand samples tested against the object (E_pen, E_avoid)
    self_points: int = 192  #: hand samples tested for self-penetration
    region_points: int = 4096  #: labelled object samples of the task region
    penetration_sdf: PenetrationSDF = "grid"  #: object SDF for the hand points (grid: fast)
    grid_resolution: int = 48
    avoid_distance: float = 0.011  #: m, hand points keep this far from disallowed parts (contact ≤ 0.30 there)
    self_adjacency_gap: float = 0.004  #: m, links this close at the open pose are adjacent
    weights: SynthesisWeights = field(default_factory=SynthesisWeights)
    annealing: AnnealingConfig = field(default_factory=AnnealingConfig)
    acceptance: AcceptanceConfig = field(default_factory=AcceptanceConfig)
    protocol: str = "lift"  #: simulator protocol (:mod:`cmt_core.sim.protocols`)
    trials: int | None = None  #: simulator trials (None: the protocol's own)
    progress: bool = False

    def __post_init__(self):
        for name in ("steps", "restarts", "max_rounds", "contacts", "object_points", "hand_points"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"SynthesisConfig.{name} must be ≥ 1, got {getattr(self, name)}")
        if int(self.settle_steps) < 0:
            raise ValueError(f"SynthesisConfig.settle_steps must be ≥ 0, got {self.settle_steps}")
        if self.contact_region not in ("distal_middle", "distal_middle_palm"):
            raise ValueError(f"contact_region must be 'distal_middle' or 'distal_middle_palm', got {self.contact_region!r}")
        if self.penetration_sdf not in ("grid", "mesh"):
            raise ValueError(f"penetration_sdf must be 'grid' or 'mesh', got {self.penetration_sdf!r}")

    def with_(self, **changes) -> "SynthesisConfig":
        """A copy with some fields changed (``dataclasses.replace``)."""
        return replace(self, **changes)
