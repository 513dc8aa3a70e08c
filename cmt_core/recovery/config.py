"""Configuration of grasp recovery (paper Sec. 3.3 and A.2, and the physics terms added here).

Two named energies:

- ``"physics"`` (the default): the paper's terms plus the depth of the object inside the
  hand (what the simulator's penetration gate reads besides the hand inside the object),
  hand self-penetration, and a closure term that pulls every part of the hand the object
  faces onto the surface, whether or not the part map names it (the paper's E_dis pulls
  only the parts the maps name, so a map that names one or two parts closes nothing).
- ``"paper"``: the paper's energy alone (A.2), kept for comparison and as an ablation.

``RecoveryConfig.preset("paper")`` and ``RecoveryConfig.preset("physics")`` build them.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

ENERGY_PRESETS = ("physics", "paper")


@dataclass(frozen=True)
class EnergyWeights:
    """Weights of the recovery energy.

    E = λ_cont·E_cont + λ_dir·E_dir + λ_h·(λ_pen·(E_pen + E_open) + λ_spen·E_spen + λ_q·E_q
        + λ_dis·E_dis + λ_close·E_close)

    The paper's defaults (A.3) are λ_cont 0.1, λ_dir 0.01, λ_h 1, λ_pen 3, λ_q 1, λ_dis 1.
    The terms are normalised so these weights balance (see :mod:`cmt_core.recovery.energy`):
    E_cont sums squared contact errors over object points, E_dir sums contact-weighted
    cosine distances, E_pen sums the depths of hand points inside the object and E_open
    those of object points inside the hand, E_spen the depths of hand points inside other
    links of the hand (all in centimetres), E_q sums squared limit violations, E_dis and
    E_close sum per-part gaps to the surface in centimetres.
    """

    contact: float = 0.1
    direction: float = 0.01
    hand: float = 1.0
    penetration: float = 3.0
    joint_limits: float = 1.0
    distance: float = 1.0
    #: weight of E_open (object points inside the hand); 0 in the paper's energy
    object_penetration: float = 3.0
    #: weight of E_spen (the hand inside itself); 0 in the paper's energy
    self_penetration: float = 3.0
    #: weight of E_close (every closure part pulled onto the surface); 0 in the paper's energy
    closure: float = 1.0

    @classmethod
    def paper(cls) -> "EnergyWeights":
        """The paper's energy: no object-in-hand, self-penetration or closure term."""
        return cls(object_penetration=0.0, self_penetration=0.0, closure=0.0)


@dataclass(frozen=True)
class RecoveryConfig:
    """Grasp recovery settings; the defaults are the ``"physics"`` energy with 8 restarts."""

    steps: int = 200  #: optimisation steps (paper: 200)
    restarts: int = 8  #: initial poses optimised per requested grasp
    lr_translation: float = 2e-3  #: Adam step for the root translation (m)
    lr_rotation: float = 1e-2  #: Adam step for the 6D rotation
    lr_joints: float = 2e-2  #: Adam step for joint values (rad)
    #: the step sizes decay (cosine) to this share by the last step; 1 = constant
    lr_final_fraction: float = 1.0
    contact_points: int = 512  #: object points used per step (all contact points, then a fixed random rest)
    nearest_refresh: int = 20  #: steps between nearest-hand-point and active-pair searches
    #: skip the object's SDF at hand points that provably stay outside it (by the SDF's
    #: Lipschitz bound) and that no distance term pulls: the same energy and gradient, less
    #: work (CPU tensors of many points only; see cmt_core.recovery.sdf_culling)
    cull_sdf: bool = True
    contact_threshold: float = 0.5  #: predicted contact above this marks a point "in contact"
    init_standoff: float = 0.02  #: initial palm offset from the Kabsch/contact fit along the palm normal (m)
    init_rotation_noise: float = 0.35  #: std of the random rotation of restarts about the fit (rad)
    init_translation_noise: float = 0.01  #: std of restart translations (m)
    #: Adam steps fitting every start's part centres (root and joints) to the robust
    #: filter's estimates before the energy is minimised; 0 keeps the starts as they are
    centre_fit_steps: int = 30
    #: a grasp whose filter validates fewer parts than this is recovered from its contact
    #: map with the closure term (no part or direction term) from palm-approach starts:
    #: three part centres are the fewest a rigid fit of the hand can use
    min_valid_parts: int = 3
    #: E_close pulls a part until its closest point is this near the surface (m); the
    #: simulator's squeeze closes the last few millimetres
    closure_margin: float = 0.003
    #: which parts E_close pulls: "all" (every part the hand has) or "distal" (fingertips,
    #: thumb and palm: the parts that oppose each other in a pinch or a wrap)
    closure_parts: str = "all"
    #: active (point, primitive) pairs per pose of E_open and E_spen between refreshes
    active_pairs: int = 96
    #: E_open's candidate pairs, kept at each refresh, among which its active pairs are
    #: chosen again at every step; 0 keeps the active pairs fixed between refreshes (a
    #: closing hand may then run into object points the term does not watch)
    pair_candidates: int = 0
    #: choose each grasp's restart by the energy plus the penetration of object points into
    #: the hand; recovery ranks candidates with :mod:`cmt_core.recovery.score` instead when
    #: a caller asks it to (the transfer pipeline does)
    select_object_penetration: bool = True
    energy: str = "physics"  #: the named energy the weights come from (see :meth:`preset`)
    weights: EnergyWeights = field(default_factory=EnergyWeights)
    seed: int = 0
    progress: bool = False  #: show a progress bar over optimisation steps

    def __post_init__(self) -> None:
        if self.steps < 0:
            raise ValueError(f"recovery steps must be 0 or more, got {self.steps}")
        if self.restarts < 1:
            raise ValueError(f"recovery restarts must be at least 1, got {self.restarts}")
        if self.pair_candidates < 0:
            raise ValueError(f"pair_candidates must be 0 or more, got {self.pair_candidates}")
        if self.closure_parts not in ("all", "distal"):
            raise ValueError(f"closure_parts must be 'all' or 'distal', got {self.closure_parts!r}")
        if self.energy not in ENERGY_PRESETS:
            raise ValueError(f"energy must be one of {', '.join(ENERGY_PRESETS)}, got {self.energy!r}")

    @classmethod
    def preset(cls, name: str, **changes) -> "RecoveryConfig":
        """The named energy ``"physics"`` or ``"paper"`` with ``changes`` applied.

        ``"paper"`` is the paper's recovery: its energy, the filter's part centres for every
        grasp (no contact-only path), restarts chosen by energy alone.
        """
        if name == "physics":
            return replace(cls(), energy="physics", **changes)
        if name == "paper":
            base = cls(energy="paper", weights=EnergyWeights.paper(), min_valid_parts=0,
                       select_object_penetration=False)
            return replace(base, **changes)
        raise ValueError(f"unknown recovery energy {name!r}; choose one of {', '.join(ENERGY_PRESETS)}")
