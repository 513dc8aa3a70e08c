"""What a category is: :class:`CategorySpec`, the parameter :class:`Sampler`, errors.

A category's ``build(sampler) -> Assembly`` draws its parameters from the sampler (which
records each one, JSON-ready) and returns the labelled parts; :meth:`CategorySpec.generate`
seeds the sampler, unions the parts (:func:`~.geometry.assemble`) and moves the result to the
canonical frame (bounding-box centre at the origin).
"""

from __future__ import annotations

import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from ...errors import CmtError
from .geometry import Part, assemble
from .labelled import LabelledMesh

Split = Literal["seen", "unseen"]


class UnknownCategoryError(CmtError, KeyError):
    """A category name that the category table does not hold."""

    def __init__(self, name: str, known: Sequence[str]):
        self.name = name
        self.known = sorted(known)
        super().__init__(
            f"unknown object category {name!r}; known categories: {', '.join(self.known)}. "
            "Names are case-insensitive; spaces, hyphens and underscores are interchangeable."
        )

    def __str__(self) -> str:  # KeyError would otherwise quote the message
        return self.args[0]


def normalize_name(name: str) -> str:
    """``"Cylinder bottle"`` / ``"cylinder-bottle"`` -> ``"cylinder_bottle"``."""
    return re.sub(r"[\s\-_]+", "_", str(name).strip().lower())


class Sampler:
    """Draws named generator parameters from a numpy Generator and records them.

    Every value lands in :attr:`params` (floats, ints, strings, booleans), so a generated
    instance documents itself. A name may be drawn once.
    """

    def __init__(self, rng: np.random.Generator):
        self.rng = rng
        self.params: dict[str, Any] = {}

    def _put(self, name: str, value: Any) -> Any:
        if name in self.params:
            raise ValueError(f"parameter {name!r} drawn twice")
        self.params[name] = value
        return value

    def uniform(self, name: str, lo: float, hi: float) -> float:
        return self._put(name, float(self.rng.uniform(lo, hi)))

    def integer(self, name: str, lo: int, hi: int) -> int:
        """An integer in ``[lo, hi]`` (both inclusive)."""
        return self._put(name, int(self.rng.integers(lo, hi + 1)))

    def choice(self, name: str, options: Sequence[str], weights: Sequence[float] | None = None) -> str:
        p = None if weights is None else np.asarray(weights, float) / np.sum(weights)
        return self._put(name, str(options[int(self.rng.choice(len(options), p=p))]))

    def flag(self, name: str, probability: float) -> bool:
        return self._put(name, bool(self.rng.random() < probability))

    def record(self, name: str, value: Any) -> Any:
        """Record a derived value (e.g. a clamped size) under ``name``."""
        if isinstance(value, (np.floating, float)):
            value = float(value)
        return self._put(name, value)


@dataclass
class Assembly:
    """What a builder returns: ``(∪ parts − ∪ cutters) ∪ after``."""

    parts: list[Part]
    cutters: list[Part] = field(default_factory=list)
    after: list[Part] = field(default_factory=list)


Extents = tuple[tuple[float, float], tuple[float, float], tuple[float, float]]


@dataclass(frozen=True)
class CategorySpec:
    """One object category: its parts, canonical frame, size range and generator."""

    name: str  #: snake_case key, e.g. ``"cylinder_bottle"``
    title: str  #: as the paper writes it, e.g. ``"cylinder bottle"``
    split: Split  #: ``"seen"`` (training categories) or ``"unseen"`` (held out), paper A.4
    parts: tuple[str, ...]  #: label vocabulary; ``LabelledMesh.face_labels`` index this
    mandatory: tuple[str, ...]  #: parts every instance has (the rest are optional)
    orientation: str  #: the canonical frame in words ("axis +z, handle towards +x")
    #: bounding-box extents (x, y, z) every instance falls in, metres: ((min, max), ...)
    extents: Extents
    build: Callable[[Sampler], Assembly]

    def __post_init__(self):
        missing = set(self.mandatory) - set(self.parts)
        if missing:
            raise ValueError(f"{self.name}: mandatory parts {sorted(missing)} not in parts")

    @property
    def optional(self) -> tuple[str, ...]:
        return tuple(p for p in self.parts if p not in self.mandatory)

    def generate(self, seed: int | np.random.Generator = 0) -> LabelledMesh:
        """One instance: a watertight labelled mesh, bounding-box centre at the origin.

        ``seed`` (a non-negative int) makes the instance reproducible; a numpy Generator is
        used as given (``LabelledMesh.seed`` is then None).
        """
        if isinstance(seed, np.random.Generator):
            rng, seed_value = seed, None
        elif isinstance(seed, (int, np.integer)) and not isinstance(seed, bool) and seed >= 0:
            seed_value = int(seed)
            rng = np.random.default_rng(seed_value)
        else:
            raise ValueError(f"seed must be a non-negative int or a numpy Generator, got {seed!r}")
        sampler = Sampler(rng)
        asm = self.build(sampler)
        mesh, labels = assemble(asm.parts, self.parts, asm.cutters, asm.after)
        centre = mesh.bounds.mean(axis=0)
        mesh.apply_translation(-centre)
        return LabelledMesh(mesh=mesh, face_labels=labels, part_names=self.parts,
                            category=self.name, seed=seed_value, params=sampler.params)
