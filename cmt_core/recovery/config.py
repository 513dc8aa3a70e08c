"""Configuration of grasp recovery (DESIGN.md §6; paper Sec. 3.3 and A.2)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class EnergyWeights:
    """Weights of the recovery energy, the paper's defaults (A.3).

    E = λ_cont·E_cont + λ_dir·E_dir + λ_h·(λ_pen·E_pen + λ_q·E_q + λ_dis·E_dis)

    The terms are normalised so these weights balance (see :mod:`cmt_core.recovery.energy`):
    E_cont sums squared contact errors over object points, E_dir sums contact-weighted
    cosine distances, E_pen sums penetration depths in centimetres over hand points, E_q
    sums squared limit violations, E_dis sums keypoint-to-target distances in centimetres.
    """

    contact: float = 0.1
    direction: float = 0.01
    hand: float = 1.0
    penetration: float = 3.0
    joint_limits: float = 1.0
    distance: float = 1.0


@dataclass(frozen=True)
class RecoveryConfig:
    """Grasp recovery settings; the defaults are the ones the benchmarks use."""

    steps: int = 200  #: optimisation steps (paper: 200)
    restarts: int = 8  #: initial poses optimised per requested grasp; the best by energy is kept
    lr_translation: float = 2e-3  #: Adam step for the root translation (m)
    lr_rotation: float = 1e-2  #: Adam step for the 6D rotation
    lr_joints: float = 2e-2  #: Adam step for joint values (rad)
    #: the step sizes decay (cosine) to this share by the last step; 1 = constant, which
    #: recovered exact maps as well or better in a sweep (benchmarks/bench_recovery.py)
    lr_final_fraction: float = 1.0
    contact_points: int = 512  #: object points used per step (all contact points, then a fixed random rest)
    nearest_refresh: int = 20  #: steps between nearest-hand-point searches (5, 10, 20 recovered exact maps equally well)
    #: skip the object's SDF at hand points that provably stay outside it (by the SDF's
    #: Lipschitz bound) and that E_dis does not pull: the same energy and gradient, less
    #: work (CPU tensors of ≥ 8192 points only; see cmt_core.recovery.sdf_culling). 64 poses
    #: × 200 steps on two threads: 0.75× the time for ShadowHand, 0.89× Inspire, 0.85× MANO
    cull_sdf: bool = True
    contact_threshold: float = 0.5  #: predicted contact above this marks a point "in contact"
    init_standoff: float = 0.02  #: initial palm offset from the Kabsch/contact fit along the palm normal (m)
    init_rotation_noise: float = 0.35  #: std of the random rotation of restarts about the fit (rad)
    init_translation_noise: float = 0.01  #: std of restart translations (m)
    #: Adam steps fitting every start's part centres (root and joints) to the robust
    #: filter's estimates before the energy is minimised; 0 keeps the starts as they are.
    #: On ShadowHand maps recovered with MANO it lowered the contact error from 0.15 to
    #: 0.09 (Inspire 0.22 → 0.22), same-hand round trips unchanged (tests/test_recovery.py)
    centre_fit_steps: int = 30
    #: choose each grasp's restart by the energy plus the penetration of object points into
    #: the hand (its collision geometry), which the energy itself does not see: on ShadowHand
    #: maps of the mug recovered with MANO it took the deepest penetration from 4.3 to 0.3 mm
    select_object_penetration: bool = True
    weights: EnergyWeights = EnergyWeights()
    seed: int = 0
    progress: bool = False  #: show a progress bar over optimisation steps
