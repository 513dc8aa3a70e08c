"""The verdict every simulator returns for one grasp (docs/simulation.md).

A :class:`GraspResult` is plain data: it serialises to JSON with :meth:`GraspResult.to_dict`
and comes back with :meth:`GraspResult.from_dict`. A grasp that could not be evaluated (bad
mesh, NaN pose, a crash inside the physics engine) gets a result with ``error`` set and
``success=False``; it never stops the rest of the batch.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any, Iterable


def _finite_or_none(x: float | None) -> float | None:
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


@dataclass
class GraspResult:
    """Outcome of one grasp under one protocol.

    ``success`` is the protocol's verdict (see :mod:`cmt_core.sim.protocols`): for ``lift`` a
    majority of the trials held the object, for ``six_directions`` every direction held it.
    A trial counts as held only when the object stayed within the protocol's displacement
    limit *and* the grasp's penetration is within the simulator's penetration limit.
    """

    success: bool  #: protocol verdict
    success_rate: float  #: mean of ``outcomes`` (0 for an error result)
    outcomes: list[bool]  #: (T,) one verdict per trial
    displacements: list[float | None]  #: (T,) metres: object motion relative to the hand
    penetration: float | None  #: metres: deepest interpenetration of hand and object
    contacts: int  #: hand bodies touching the object (links in SAPIEN, parts in geometry)
    coverage: float | None = None  #: fraction of hand surface points within ±2 mm of the object
    error: str | None = None  #: why the grasp could not be evaluated, or None
    simulator: str = ""
    protocol: str = ""
    seed: int = 0
    extras: dict[str, Any] = field(default_factory=dict)  #: backend-specific JSON-ready details
    parameters: dict[str, Any] = field(default_factory=dict)  #: protocol and object physics it ran with

    @property
    def trials(self) -> int:
        return len(self.outcomes)

    @classmethod
    def failure(cls, error: str, *, simulator: str = "", protocol: str = "", seed: int = 0, parameters: dict | None = None, **extras) -> "GraspResult":
        """The result of a grasp that could not be evaluated."""
        return cls(
            success=False,
            success_rate=0.0,
            outcomes=[],
            displacements=[],
            penetration=None,
            contacts=0,
            coverage=None,
            error=error,
            simulator=simulator,
            protocol=protocol,
            seed=seed,
            extras=dict(extras),
            parameters=dict(parameters or {}),
        )

    def to_dict(self) -> dict:
        """JSON-ready dict: NaN and infinity become ``None``; numpy scalars become floats."""
        out = asdict(self)
        out["success"] = bool(self.success)
        out["success_rate"] = float(self.success_rate)
        out["outcomes"] = [bool(o) for o in self.outcomes]
        out["displacements"] = [_finite_or_none(d) for d in self.displacements]
        out["penetration"] = _finite_or_none(self.penetration)
        out["coverage"] = _finite_or_none(self.coverage)
        out["contacts"] = int(self.contacts)
        out["seed"] = int(self.seed)
        out["extras"] = _jsonable(self.extras)
        out["parameters"] = _jsonable(self.parameters)
        return out

    @classmethod
    def from_dict(cls, data: dict) -> "GraspResult":
        known = {f for f in cls.__dataclass_fields__}
        return cls(**{k: v for k, v in data.items() if k in known})


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if hasattr(x, "tolist"):  # numpy / torch scalars and arrays
        return _jsonable(x.tolist())
    if isinstance(x, float):
        return _finite_or_none(x)
    return x


def summarize(results: Iterable[GraspResult]) -> dict:
    """Figures over a batch: SR (fraction of grasps whose verdict is success), the mean trial
    success rate, mean/max penetration (mm), mean coverage and the number of error results.

    Error results count as failures in ``success`` and ``mean_trial_rate``; penetration and
    coverage are averaged over the grasps that have them.
    """
    results = list(results)
    n = len(results)
    ok = [r for r in results if r.error is None]
    pens = [r.penetration for r in ok if _finite_or_none(r.penetration) is not None]
    covs = [r.coverage for r in ok if _finite_or_none(r.coverage) is not None]
    return {
        "grasps": n,
        "errors": n - len(ok),
        "success": (sum(bool(r.success) for r in results) / n) if n else None,
        "mean_trial_rate": (sum(r.success_rate for r in results) / n) if n else None,
        "penetration_mm_mean": 1000 * sum(pens) / len(pens) if pens else None,
        "penetration_mm_max": 1000 * max(pens) if pens else None,
        "coverage_mean": sum(covs) / len(covs) if covs else None,
        "trials": sum(r.trials for r in results),
    }
