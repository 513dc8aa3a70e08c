"""Evaluation protocols shared by every simulator backend.

Two protocols, both seeded and both run by every backend on the same trial set, so the
verdicts of SAPIEN and of the geometry fallback can be compared trial by trial:

``lift`` (the paper's appendix A.4, after GenDexGrasp)
    Squeeze first (:mod:`cmt_core.sim.squeeze`: hand points within 5 mm of the object and
    facing it are moved 2 mm towards it by one gradient step on the joints, which becomes
    the joints' position target). Then gravity (9.8 m/s²) is switched on, the hand is raised
    10 cm, and held for 60 steps (a step is 1/60 s, IsaacGym's default). A trial succeeds
    when the object's displacement relative to the hand stays below 2 cm. There are 10
    trials per grasp; in trial ``t`` the hand–object pair is rotated by a random rotation
    ``R_t`` relative to gravity (the same ``R_t`` for every grasp of a batch, drawn from
    ``seed``). The grasp's ``success_rate`` is the mean over trials (the paper's SR); its
    boolean ``success`` is ``success_rate >= 0.5``.

``six_directions`` (DexGraspNet's test)
    The same squeeze, then with the hand held fixed, gravity along +x, −x, +y, −y, +z, −z
    of the object frame in turn (6 trials), each held for 60 steps. Success when the object
    stays within 2 cm in all six.

Backends realise "gravity along g in the object frame" by rotating the pair with a rotation
``R`` such that ``R g = (0, 0, −1)`` and keeping world gravity along −z
(:func:`trial_rotations`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, Union

import numpy as np

ProtocolName = Literal["lift", "six_directions"]
PROTOCOL_NAMES: tuple[str, ...] = ("lift", "six_directions")

GRAVITY = 9.8  #: m/s², the paper's value
SQUEEZE_RULES: tuple[str, ...] = ("cmt", "dexgraspnet")  #: values of ``squeeze_rule``
STEP_DT = 1.0 / 60.0  #: s, one protocol step (IsaacGym's default control rate)


@dataclass(frozen=True)
class _TestLimits:
    """Fields every protocol shares (metres, seconds of 1/60 s steps, m/s²)."""

    squeeze_steps: int = 15  #: steps of closing onto the object before gravity is on
    hold_steps: int = 60  #: steps held (after the raise, for lift)
    max_displacement: float = 0.02  #: m, object motion relative to the hand
    max_rotation: float | None = None  #: rad, object rotation relative to the hand; None: not checked
    gravity: float = GRAVITY  #: m/s², the weight's acceleration along the trial's direction
    contact_at_end: bool = False  #: a trial also needs a hand link touching the object at its end
    squeeze_select: float = 0.005  #: m, hand points this close to the object are squeezed
    squeeze_push: float = 0.002  #: m, how far the squeeze moves them towards the object
    #: how the squeeze step is taken: "cmt" (scaled so the points move ``squeeze_push``,
    #: :func:`~cmt_core.sim.squeeze.squeeze_joints`) or "dexgraspnet" (one point per part, the
    #: unscaled gradient step of DexGraspNet, :func:`~cmt_core.sim.squeeze.squeeze_joints_dexgraspnet`)
    squeeze_rule: str = "cmt"

    def to_dict(self) -> dict:
        from dataclasses import asdict

        return asdict(self)


@dataclass(frozen=True)
class LiftProtocol(_TestLimits):
    name: str = "lift"
    trials: int = 10
    lift_height: float = 0.10  #: m the hand is raised
    lift_steps: int = 30  #: steps the raise takes (0.5 s, 0.2 m/s)
    success_fraction: float = 0.5  #: ``success`` when ``success_rate`` reaches this

    def verdict(self, outcomes: list[bool]) -> bool:
        return bool(outcomes) and float(np.mean(outcomes)) >= self.success_fraction


@dataclass(frozen=True)
class SixDirectionsProtocol(_TestLimits):
    name: str = "six_directions"
    trials: int = 6  #: always six: ±x, ±y, ±z
    lift_height: float = 0.0  #: the hand stays fixed
    lift_steps: int = 0

    def verdict(self, outcomes: list[bool]) -> bool:
        return len(outcomes) == 6 and all(outcomes)


Protocol = Union[LiftProtocol, SixDirectionsProtocol]

#: gravity directions of ``six_directions`` in the object frame, in trial order
SIX_DIRECTIONS = np.array(
    [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], dtype=np.float64
)


def get_protocol(name, trials: int | None = None, **limits) -> Protocol:
    """The protocol called ``name`` (or a protocol object), with ``trials`` overriding lift's
    10 trials and ``limits`` overriding its other fields (:class:`LiftProtocol`,
    :class:`SixDirectionsProtocol`).

    ``six_directions`` always has six trials; asking for another number is an error.
    """
    from dataclasses import fields, replace

    if isinstance(name, (LiftProtocol, SixDirectionsProtocol)):
        base, name = name, name.name
    elif name == "lift":
        base = LiftProtocol()
    elif name == "six_directions":
        base = SixDirectionsProtocol()
    else:
        raise ValueError(f"unknown protocol {name!r}; choose one of {', '.join(PROTOCOL_NAMES)}")
    known = {f.name for f in fields(base)} - {"name", "trials"}
    unknown = sorted(set(limits) - known)
    if unknown:
        raise ValueError(f"unknown {name} protocol setting(s) {unknown}; known: {', '.join(sorted(known))}")
    if name == "lift":
        if trials is not None and int(trials) < 1:
            raise ValueError(f"lift needs at least one trial, got trials={trials}")
        if trials is not None:
            limits["trials"] = int(trials)
    elif trials not in (None, 6):
        raise ValueError(
            f"six_directions always runs 6 trials (gravity along ±x, ±y, ±z); got trials={trials}. "
            "Leave trials unset, or use protocol='lift' for a chosen number of trials."
        )
    out = replace(base, **limits) if limits else base
    _check_limits(out)
    return out


def _check_limits(p: Protocol) -> None:
    for field_name in ("max_displacement", "gravity", "squeeze_select", "squeeze_push", "lift_height"):
        v = getattr(p, field_name)
        if not (isinstance(v, (int, float)) and np.isfinite(v) and v >= 0):
            raise ValueError(f"protocol setting {field_name} must be a finite number >= 0, got {v!r}")
    if p.squeeze_rule not in SQUEEZE_RULES:
        raise ValueError(f"protocol setting squeeze_rule must be one of {', '.join(SQUEEZE_RULES)}, got {p.squeeze_rule!r}")
    if p.max_rotation is not None and not (np.isfinite(p.max_rotation) and p.max_rotation > 0):
        raise ValueError(f"protocol setting max_rotation must be > 0 rad (or unset), got {p.max_rotation!r}")
    for field_name in ("hold_steps", "squeeze_steps", "lift_steps"):
        if int(getattr(p, field_name)) < 0:
            raise ValueError(f"protocol setting {field_name} must be >= 0")


def rotation_taking(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(3, 3) the smallest rotation with ``R a = b`` (unit vectors)."""
    a = np.asarray(a, dtype=np.float64) / np.linalg.norm(a)
    b = np.asarray(b, dtype=np.float64) / np.linalg.norm(b)
    v = np.cross(a, b)
    c = float(a @ b)
    if c < -1 + 1e-9:  # opposite: half turn about any axis orthogonal to a
        axis = np.cross(a, [1.0, 0, 0])
        if np.linalg.norm(axis) < 1e-6:
            axis = np.cross(a, [0, 1.0, 0])
        axis /= np.linalg.norm(axis)
        return 2 * np.outer(axis, axis) - np.eye(3)
    k = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + k + k @ k / (1 + c)


def trial_rotations(protocol: Protocol, seed: int = 0) -> np.ndarray:
    """(T, 3, 3) rotations from the object frame to the world frame (gravity along world −z).

    ``lift``: uniformly random rotations drawn from ``seed`` (the first trial is random too).
    ``six_directions``: ``R_t`` takes the t-th direction of :data:`SIX_DIRECTIONS` to −z.
    """
    if protocol.name == "lift":
        from scipy.spatial.transform import Rotation

        return Rotation.random(protocol.trials, random_state=np.random.default_rng(seed)).as_matrix()
    down = np.array([0.0, 0.0, -1.0])
    return np.stack([rotation_taking(d, down) for d in SIX_DIRECTIONS])


def gravity_directions(protocol: Protocol, seed: int = 0) -> np.ndarray:
    """(T, 3) unit gravity direction of each trial in the object frame (``R_tᵀ (0, 0, −1)``)."""
    R = trial_rotations(protocol, seed)
    return np.einsum("tji,j->ti", R, np.array([0.0, 0.0, -1.0]))
