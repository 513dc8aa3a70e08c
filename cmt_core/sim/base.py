"""What a simulator is, and the shared batch loop that keeps one bad grasp from stopping a batch.

Every simulator plugin returns an object with this interface (:class:`Simulator`)::

    results = simulator.evaluate(hand, poses, mesh, protocol="lift", seed=0, trials=None)

- ``hand``: a :class:`~cmt_core.hands.model.HandModel`;
- ``poses``: (B, 9 + D) grasp poses of ``hand`` in the object frame (metres);
- ``mesh``: a ``trimesh.Trimesh`` in metres, object-centred;
- ``protocol``: ``"lift"`` or ``"six_directions"``, or a protocol object with changed limits
  (:func:`cmt_core.sim.protocols.get_protocol`); the object's mass and friction are options
  of the simulator itself (:mod:`cmt_core.sim.physics`);
- ``seed``: draws the trial rotations; the same seed gives the same verdicts;
- ``trials``: overrides lift's 10 trials.

It returns B :class:`~cmt_core.sim.result.GraspResult` in the order of ``poses``, each with
the ``parameters`` it ran with. Misuse of the
API (unknown protocol, poses of the wrong width) raises; anything that goes wrong with one
grasp or with the object (a NaN pose, a mesh that cannot be decomposed, an engine error)
becomes an error result and the batch carries on.

:class:`GraspSimulator` implements that loop; a backend subclasses it and writes
:meth:`GraspSimulator.prepare_object` and :meth:`GraspSimulator.evaluate_grasp`.
"""

from __future__ import annotations

import abc
import traceback
from typing import Any, Protocol as TypingProtocol, runtime_checkable

import torch
from torch import Tensor

from .object_geometry import DEFAULT_DENSITY, ObjectGeometry, check_mesh, mesh_digest
from .protocols import Protocol, get_protocol
from .result import GraspResult

DEFAULT_MAX_PENETRATION = 0.005  #: m; a deeper grasp fails every trial (both backends)


@runtime_checkable
class Simulator(TypingProtocol):
    """The interface of a loaded simulator (what ``SimulatorSpec.load()`` returns)."""

    name: str

    def evaluate(self, hand, poses: Tensor, mesh, protocol: str = "lift", seed: int = 0, trials: int | None = None) -> list[GraspResult]:
        ...


class GraspSimulator(abc.ABC):
    """Base class of cmt's simulator backends: validation, error capture, shared measures.

    ``max_penetration`` (m): a grasp whose penetration
    (:meth:`~cmt_core.sim.object_geometry.ObjectGeometry.measure`) exceeds it fails every
    trial, whatever the physics says: a deeply interpenetrating pose is not a grasp.
    """

    name: str = "simulator"

    def __init__(
        self,
        *,
        max_penetration: float = DEFAULT_MAX_PENETRATION,
        density: float | None = None,
        mass: float | None = None,
        friction: float | None = None,
    ):
        from .physics import ObjectPhysics

        self.max_penetration = float(max_penetration)
        self.density = float(DEFAULT_DENSITY if density is None else density)
        self.mass = None if mass is None else float(mass)  #: kg, fixed object mass (None: density)
        self.friction = None if friction is None else float(friction)
        if friction is not None:
            ObjectPhysics(mass=self.mass, density=self.density, friction=self.friction)  # validates
        self._objects: dict[str, Any] = {}

    # ------------------------------------------------------------------ backend hooks
    @abc.abstractmethod
    def prepare_object(self, geometry: ObjectGeometry) -> Any:
        """Backend data for one object (e.g. its convex decomposition); may raise."""

    @abc.abstractmethod
    def evaluate_grasp(self, hand, pose: Tensor, geometry: ObjectGeometry, prepared: Any, protocol: Protocol, seed: int) -> GraspResult:
        """Evaluate one (1, 9 + D) pose; raise on failure (the loop records it)."""

    # ------------------------------------------------------------------ the batch loop
    def evaluate(self, hand, poses: Tensor, mesh, protocol="lift", seed: int = 0, trials: int | None = None) -> list[GraspResult]:
        """``protocol``: a name or a protocol object (:func:`~cmt_core.sim.protocols.get_protocol`)."""
        proto = get_protocol(protocol, trials)
        poses = torch.as_tensor(poses)
        if poses.ndim == 1:
            poses = poses[None]
        if poses.ndim != 2 or poses.shape[1] != hand.pose_dim:
            raise ValueError(
                f"{self.name}: poses for hand {hand.name!r} must have shape (B, {hand.pose_dim}), got {tuple(poses.shape)}"
            )
        poses = poses.to(device=hand.device, dtype=hand.dtype)
        tag = dict(simulator=self.name, protocol=proto.name, seed=int(seed))
        try:
            geometry, prepared = self._object(mesh)
        except Exception as exc:  # a bad object fails every grasp, with the reason
            why = f"object cannot be simulated: {_describe(exc)}"
            params = self.parameters(proto)
            return [GraspResult.failure(why, **tag, parameters=params) for _ in range(poses.shape[0])]
        tag["parameters"] = self.parameters(proto, geometry)
        results = []
        for i in range(poses.shape[0]):
            pose = poses[i : i + 1]
            if not bool(torch.isfinite(pose).all()):
                results.append(GraspResult.failure("pose has NaN or infinite values", **tag))
                continue
            try:
                res = self.evaluate_grasp(hand, pose, geometry, prepared, proto, int(seed))
            except Exception as exc:
                res = GraspResult.failure(_describe(exc), **tag, traceback=traceback.format_exc(limit=6))
            if not res.parameters:
                res.parameters = tag["parameters"]
            results.append(res)
        return results

    def _object(self, mesh):
        """ObjectGeometry and prepared backend data, cached per mesh content."""
        check_mesh(mesh)
        key = f"{mesh_digest(mesh)}-{self.density}-{self.mass}"
        if key not in self._objects:
            geometry = ObjectGeometry(mesh, density=self.density, mass=self.mass)
            self._objects = {key: (geometry, self.prepare_object(geometry))}  # keep one object
        return self._objects[key]

    # ------------------------------------------------------------------ helpers for backends
    def parameters(self, protocol, geometry: ObjectGeometry | None = None) -> dict:
        """JSON-ready record of what a result was run with: the protocol's every field and the
        object's physics (mass used, how it was set, density, friction, penetration limit)."""
        obj = {
            "mass_setting": self.mass,
            "density_setting": self.density,
            "friction": self.friction,
            "max_penetration": self.max_penetration,
        }
        if geometry is not None:
            obj.update(mass=geometry.mass, mass_source=geometry.mass_source, volume=geometry.volume)
        return {"protocol": protocol.to_dict() | {"name": protocol.name, "trials": protocol.trials}, "object": obj}

    def finish(self, *, outcomes: list[bool], displacements: list[float | None], measures: dict, contacts: int, protocol: Protocol, seed: int, extras: dict, geometry: ObjectGeometry | None = None) -> GraspResult:
        """Apply the penetration gate and the protocol's verdict to raw per-trial outcomes."""
        pen_ok = measures["penetration"] <= self.max_penetration
        final = [bool(o) and pen_ok for o in outcomes]
        extras = dict(extras)
        extras.update(
            held=[bool(o) for o in outcomes],
            penetration_ok=bool(pen_ok),
            max_penetration=self.max_penetration,
            penetration_hand_in_object=measures["penetration_hand_in_object"],
            penetration_object_in_hand=measures["penetration_object_in_hand"],
        )
        return GraspResult(
            parameters=self.parameters(protocol, geometry),
            success=protocol.verdict(final),
            success_rate=float(sum(final) / len(final)) if final else 0.0,
            outcomes=final,
            displacements=[None if d is None else float(d) for d in displacements],
            penetration=float(measures["penetration"]),
            contacts=int(contacts),
            coverage=float(measures["coverage"]),
            error=None,
            simulator=self.name,
            protocol=protocol.name,
            seed=seed,
            extras=extras,
        )


def _describe(exc: BaseException) -> str:
    msg = str(exc).strip() or repr(exc)
    return f"{type(exc).__name__}: {msg}"
