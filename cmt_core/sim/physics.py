"""Named physical parameters of an evaluation: the object's mass and friction, and presets.

An evaluation is fixed by two groups of settings:

- :class:`ObjectPhysics`: the object's mass (a fixed ``mass`` in kg, or ``density`` in kg/m³
  times its volume when ``mass`` is None) and the Coulomb friction μ between hand and
  object. These become simulator options (``registry.load_simulator(name, **physics.options())``);
  both built-in backends take ``mass``, ``density`` and ``friction``.
- the protocol (:mod:`cmt_core.sim.protocols`): test kind, trials, lift height, hold steps,
  displacement and rotation limits, gravity, squeeze distances.

:data:`PRESETS` names the combinations that follow each published protocol as closely as
SAPIEN on the CPU allows (docs/simulation.md has the table and what each one cannot copy):

``cmt`` (the default; ``paper``)
    The paper's appendix A.4 where it states something: lift over 10 cm, displacement below
    2 cm after 60 steps, 10 randomised trials, gravity 9.8 m/s². Where it is silent, the
    common practice of DexGraspBench: a fixed 0.1 kg object and μ 0.6.
``dexgraspnet``
    DexGraspNet's IsaacGym check (``utils/isaac_validator.py``): hand fixed, gravity along
    six directions, 100 steps of 1/60 s, μ 3 on hand and object, density 500 kg/m³; a
    trial holds when the hand still touches the object at the end (here also: the object
    moved less than 10 cm). Its squeeze is DexGraspNet's ``validate_grasps.py`` rule: per
    hand part the point nearest the object if within 1 mm, a target 1 mm further in, and
    the joints moved by 500 × the gradient (:func:`~cmt_core.sim.squeeze.squeeze_joints_dexgraspnet`).
``dexgraspbench``
    DexGraspBench's MuJoCo check: 0.1 kg, μ 0.6, a force of 10 m/s² × mass along six
    directions in turn, a trial fails when the object moves more than 5 cm or turns more
    than 15°.
``six_directions``
    cmt's defaults (0.1 kg, μ 0.6, 2 cm) on the six-direction test.
``legacy``
    What cmt used before the presets: lift, density 500 kg/m³ (mass growing with size
    cubed), μ 0.5.

A TOML file (``cmt evaluate --protocol-config FILE``) starts from a preset and overrides
single values::

    preset = "dexgraspbench"      # optional, default "cmt"
    [object]
    mass = 0.2                    # kg; or density = 500 (then the mass follows the volume)
    friction = 0.8
    [test]
    protocol = "lift"             # or "six_directions"
    trials = 10
    max_displacement = 0.02       # m
    max_rotation_deg = 15         # degrees (max_rotation in rad is accepted too)
    lift_height = 0.10            # m
    hold_steps = 60
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Literal

from .protocols import Protocol, get_protocol

DEFAULT_MASS = 0.1  #: kg, DexGraspBench's object mass (the paper does not state one)
DEFAULT_FRICTION = 0.6  #: DexGraspBench's tangential μ (DexGraspNet uses 3)
DEFAULT_DENSITY = 500.0  #: kg/m³, used only when ``mass`` is None (DexGraspNet's density)


@dataclass(frozen=True)
class ObjectPhysics:
    """The object's mass and friction (simulator options)."""

    mass: float | None = DEFAULT_MASS  #: kg, fixed whatever the size; None: density × volume
    density: float = DEFAULT_DENSITY  #: kg/m³, only used when ``mass`` is None
    friction: float = DEFAULT_FRICTION  #: Coulomb μ (static = dynamic) between hand and object

    def __post_init__(self):
        if self.mass is not None and not (math.isfinite(self.mass) and self.mass > 0):
            raise ValueError(f"object mass must be > 0 kg, got {self.mass!r}")
        if not (math.isfinite(self.density) and self.density > 0):
            raise ValueError(f"object density must be > 0 kg/m³, got {self.density!r}")
        if not (math.isfinite(self.friction) and self.friction >= 0):
            raise ValueError(f"friction must be >= 0, got {self.friction!r}")

    def options(self) -> dict:
        """Keyword options for ``registry.load_simulator`` (both built-in backends take them)."""
        return {"mass": self.mass, "density": self.density, "friction": self.friction}


@dataclass(frozen=True)
class Preset:
    """A named evaluation: protocol name, its overrides, the object's physics, the source."""

    name: str
    protocol: Literal["lift", "six_directions"]
    object: ObjectPhysics = field(default_factory=ObjectPhysics)
    limits: dict = field(default_factory=dict)  #: protocol field overrides
    source: str = ""
    trials: int | None = None  #: lift trials (None: the protocol's default)

    def make_protocol(self, trials: int | None = None) -> Protocol:
        return get_protocol(self.protocol, self.trials if trials is None else trials, **self.limits)

    def describe(self, trials: int | None = None) -> dict:
        """JSON-ready record of every parameter (what result files store)."""
        return {"preset": self.name, "source": self.source, "object": asdict(self.object),
                "protocol": self.make_protocol(trials).to_dict() | {"name": self.protocol}}


PRESETS: dict[str, Preset] = {
    p.name: p
    for p in (
        Preset("cmt", "lift", source="paper A.4 (lift 10 cm, < 2 cm after 60 steps, 10 trials); 0.1 kg and μ 0.6 as DexGraspBench"),
        Preset("paper", "lift", source="same as cmt: paper A.4, with DexGraspBench's mass and friction where the paper is silent"),
        Preset(
            "dexgraspnet", "six_directions",
            object=ObjectPhysics(mass=None, density=500.0, friction=3.0),
            limits=dict(hold_steps=100, max_displacement=0.10, contact_at_end=True, squeeze_select=0.001, squeeze_push=0.001,
                        squeeze_rule="dexgraspnet"),
            source="DexGraspNet isaac_validator.py: 6 directions, 100 steps, μ 3, 500 kg/m³, contact kept; "
                   "validate_grasps.py's squeeze (a point per part within 1 mm, 1 mm targets, gradient × 500)",
        ),
        Preset(
            "dexgraspbench", "six_directions",
            object=ObjectPhysics(mass=0.1, friction=0.6),
            limits=dict(gravity=10.0, max_displacement=0.05, max_rotation=math.radians(15.0)),
            source="DexGraspBench: 0.1 kg, μ 0.6, 10 m/s² × mass along 6 directions, < 5 cm and < 15°",
        ),
        Preset("six_directions", "six_directions", source="cmt's object physics (0.1 kg, μ 0.6) on the six-direction test"),
        Preset(
            "legacy", "lift", object=ObjectPhysics(mass=None, density=500.0, friction=0.5),
            source="cmt before the presets: density 500 kg/m³, μ 0.5",
        ),
    )
}
DEFAULT_PRESET = "cmt"
PRESET_NAMES: tuple[str, ...] = tuple(PRESETS)


def get_preset(name: str) -> Preset:
    try:
        return PRESETS[name]
    except KeyError:
        raise ValueError(f"unknown preset {name!r}; choose one of {', '.join(PRESET_NAMES)}") from None


_OBJECT_KEYS = {"mass", "density", "friction"}
_TEST_KEYS = {"protocol", "trials", "max_rotation_deg"}


def preset_from_mapping(data: dict, *, origin: str = "protocol config") -> Preset:
    """A :class:`Preset` from a parsed TOML mapping (see the module docstring)."""
    unknown = sorted(set(data) - {"preset", "object", "test"})
    if unknown:
        raise ValueError(f"{origin}: unknown top-level key(s) {unknown}; expected preset, [object], [test]")
    base = get_preset(str(data.get("preset", DEFAULT_PRESET)))
    obj = dict(data.get("object", {}))
    bad = sorted(set(obj) - _OBJECT_KEYS)
    if bad:
        raise ValueError(f"{origin}: unknown [object] key(s) {bad}; known: {', '.join(sorted(_OBJECT_KEYS))}")
    if "mass" in obj and "density" in obj:
        raise ValueError(f"{origin}: give either [object] mass (kg) or density (kg/m³), not both")
    physics = base.object
    if "density" in obj:
        physics = replace(physics, mass=None, density=float(obj["density"]))
    if "mass" in obj:
        physics = replace(physics, mass=float(obj["mass"]))
    if "friction" in obj:
        physics = replace(physics, friction=float(obj["friction"]))
    test = dict(data.get("test", {}))
    protocol = str(test.pop("protocol", base.protocol))
    limits = dict(base.limits) if protocol == base.protocol else {}
    if "max_rotation_deg" in test:
        if "max_rotation" in test:
            raise ValueError(f"{origin}: give max_rotation (rad) or max_rotation_deg, not both")
        limits["max_rotation"] = math.radians(float(test.pop("max_rotation_deg")))
    trials = test.pop("trials", None)
    limits.update(test)
    preset = Preset(base.name + "+file", protocol, physics, limits, f"{origin} over preset {base.name}",
                    None if trials is None else int(trials))
    try:
        preset.make_protocol()
    except ValueError as exc:
        raise ValueError(f"{origin}: {exc}") from None
    return preset


def load_protocol_config(path: str | Path) -> Preset:
    """A :class:`Preset` from a TOML file (raises ``ValueError`` saying what is wrong)."""
    import tomllib

    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ValueError(f"protocol config {path} does not exist") from None
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"protocol config {path} is not valid TOML: {exc}") from None
    return preset_from_mapping(data, origin=str(path))
