"""The geometry backend: static force closure with friction cones, no physics engine.

For each trial of a protocol (:mod:`cmt_core.sim.protocols`) the backend asks whether the
hand's contacts could hold the object against gravity along that trial's direction ``g``
(object frame), by one linear program (``scipy.optimize.linprog``, HiGHS):

- **contacts**: hand surface samples whose signed distance to the object is at most
  ``contact_distance`` (2 mm: the squeeze's push, so exactly the points the physics backend
  presses into contact; points inside the object count too) and whose outward normal faces
  the object (``n_hand · n_obj < 0``); of the distances tried, 2 mm agreed best on average with
  SAPIEN's verdicts over the hands. Each contact acts at the closest object point
  ``c_i`` with the object's outward normal ``n_i`` there. Contacts are thinned to one per
  ``cluster_size`` (3 mm) voxel and at most ``max_contacts`` (64) by farthest-point sampling.
- **friction**: soft-finger contacts (Murray, Li & Sastry 1994, §5.2): Coulomb friction of
  coefficient ``friction`` (μ = 0.6, :mod:`cmt_core.sim.physics`) plus torsional friction about the normal up to
  ``γ f_n`` with ``γ = torsional_friction`` = (2/3) μ a for a uniformly pressed contact patch
  of radius a = 4 mm (1.33 mm). The cone is linearised by its generators, each with unit
  normal force: ``cone_edges`` (8) friction edges ``e_ik = −n_i + μ(cos φ_k t1 + sin φ_k t2)``
  (torque ``(c_i − x_com) × e_ik``) and two pure pushes ``−n_i`` with extra torque ``±γ n_i``;
  a contact's wrench is a non-negative combination, its normal force the sum of weights.
  Without the torsional term a two-fingertip pinch (two point contacts) can never resist a
  torque about the line through its contacts, which real fingertips do; with sparse hand
  samples (one contact point per fingertip) every such pinch was rejected.
- **balance**: ``Σ f_i + m G g = 0`` and ``Σ (c_i − x_com) × f_i = 0`` (torques about the
  centre of mass; rows scaled by the object size), with ``m`` the fixed ``mass`` (0.1 kg)
  or ``volume × density`` when ``mass`` is None, and G the protocol's ``gravity`` (9.8 m/s²).
- **bounded forces** (``force_bound="per_part"``, the default): minimise the largest normal
  force any one touching canonical part presses with; the trial holds when the LP is
  feasible and that minimum is at most ``max_part_force`` (8 N: about what the SAPIEN
  backend's drives press a fingertip with). The bound rejects contact sets that need large
  internal forces (nearly degenerate ones) and objects too heavy for the hand, and lets a
  hand with more touching parts hold more. ``force_bound="total"`` is the older model: the
  least total normal force at most ``max_total_force`` (10 N); with the 0.1 kg default mass
  it rejected reference box pinches that SAPIEN holds (two fingertips need more than that
  in total against the box's weight along the faces). docs/simulation.md gives the
  measurements behind these values and the agreement with SAPIEN.

A trial counts as held only when, in addition, the grasp's penetration is at most
``max_penetration`` (5 mm). The lift's raise is quasi-static here (its acceleration is not
modelled), and there is no motion, so per-trial displacements are ``None`` and the
protocol's rotation limit and ``contact_at_end`` have nothing to act on (a held trial keeps
its contacts by construction).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
import torch

from cmt_core.sim.base import DEFAULT_MAX_PENETRATION, GraspSimulator
from cmt_core.sim.physics import DEFAULT_DENSITY, DEFAULT_FRICTION, DEFAULT_MASS
from cmt_core.sim.protocols import gravity_directions
from cmt_core.sim.result import GraspResult


@dataclass(frozen=True)
class GeometryConfig:
    friction: float = DEFAULT_FRICTION  #: Coulomb coefficient μ
    cone_edges: int = 8  #: edges of the friction pyramid
    torsional_friction: float = 0.5 * 0.004 * 2 / 3  #: m, γ = (2/3) μ a, patch radius a = 4 mm
    contact_distance: float = 0.002  #: m, hand points this close (or inside) are contacts
    cluster_size: float = 0.003  #: m, voxel size for thinning contacts
    max_contacts: int = 64
    force_bound: Literal["per_part", "total"] = "per_part"  #: which normal force is bounded
    max_part_force: float = 8.0  #: N, bound on the normal force of each touching part ("per_part")
    max_total_force: float = 10.0  #: N, bound on the total normal force ("total", the older model)
    max_penetration: float = DEFAULT_MAX_PENETRATION  #: m
    mass: float | None = DEFAULT_MASS  #: kg, fixed object mass; None: ``density`` × volume
    density: float = DEFAULT_DENSITY  #: kg/m³


class GeometrySimulator(GraspSimulator):
    """Force-closure verdicts from contacts, friction cones and one LP per gravity direction."""

    name = "geometry"

    def __init__(self, config: GeometryConfig | None = None, **overrides):
        from dataclasses import replace

        cfg = replace(config or GeometryConfig(), **overrides)
        super().__init__(max_penetration=cfg.max_penetration, density=cfg.density, mass=cfg.mass, friction=cfg.friction)
        self.config = cfg

    def prepare_object(self, geometry):
        return None

    # ------------------------------------------------------------------ one grasp
    def evaluate_grasp(self, hand, pose, geometry, prepared, protocol, seed) -> GraspResult:
        cfg = self.config
        with torch.no_grad():
            state = hand.forward(pose)
        pts = state.surface_points[0].double().cpu().numpy()
        nrm = state.surface_normals[0].double().cpu().numpy()
        q = geometry.query(pts, max_distance=max(0.01, cfg.contact_distance))
        measures = geometry.measure(hand, state, 0, hand_query=q)

        close = np.isfinite(q.distance) & (q.distance <= cfg.contact_distance)
        facing = np.einsum("ij,ij->i", nrm, np.nan_to_num(q.normal)) < 0
        idx = np.nonzero(close & facing)[0]
        idx = _thin(q.closest[idx], idx, cfg.cluster_size, cfg.max_contacts)
        parts = sorted({int(p) for p in hand.surface_parts[torch.as_tensor(idx, dtype=torch.long)].tolist()}) if idx.size else []

        gdirs = gravity_directions(protocol, seed)
        labels = hand.surface_parts.cpu().numpy()[idx] if idx.size else np.zeros(0, dtype=np.int64)
        held, forces = [], []
        for g in gdirs:
            ok, need = self._holds(q.closest[idx], q.normal[idx], labels, geometry, g, protocol.gravity)
            held.append(ok)
            forces.append(need)
        return self.finish(
            outcomes=held,
            displacements=[None] * len(held),
            measures=measures,
            contacts=len(parts),
            protocol=protocol,
            seed=seed,
            geometry=geometry,
            extras={
                "contact_points": int(idx.size),
                "contact_parts": parts,
                # N per trial, None where infeasible: the least normal force of the most loaded
                # part ("per_part") or the least total normal force ("total")
                f"min_{cfg.force_bound}_normal_force": forces,
                "object_mass": geometry.mass,
                "gravity_directions": gdirs.tolist(),
            },
        )

    def _holds(self, points: np.ndarray, normals: np.ndarray, labels: np.ndarray, geometry, g: np.ndarray, gravity: float) -> tuple[bool, float | None]:
        """Can bounded contact forces at ``points`` balance the weight along ``g``?"""
        from scipy.optimize import linprog

        cfg = self.config
        K = points.shape[0]
        if K == 0:
            return False, None
        E = cfg.cone_edges
        phi = 2 * np.pi * np.arange(E) / E
        t1, t2 = _tangents(normals)
        push = -normals  # (K, 3) the normal force pushes into the object
        # generators of each contact's wrench cone, all with unit normal force:
        # E friction edges (push + μ·tangent), and push with ±γ torsion about the normal
        edges = push[:, None, :] + cfg.friction * (
            np.cos(phi)[None, :, None] * t1[:, None, :] + np.sin(phi)[None, :, None] * t2[:, None, :]
        )  # (K, E, 3)
        lever = points - geometry.centre_of_mass  # (K, 3)
        torques = np.cross(lever[:, None, :], edges)  # (K, E, 3)
        gamma = cfg.torsional_friction
        if gamma > 0:
            forces = np.concatenate([edges, push[:, None, :], push[:, None, :]], axis=1)  # (K, E + 2, 3)
            base = np.cross(lever, push)
            twist = np.stack([base + gamma * normals, base - gamma * normals], axis=1)
            torques = np.concatenate([torques, twist], axis=1)
        else:
            forces = edges
        G = forces.shape[1]
        length = max(geometry.scale, 1e-3)
        A = np.concatenate([forces.reshape(-1, 3).T, torques.reshape(-1, 3).T / length], axis=0)  # (6, K G)
        weight = geometry.mass * float(gravity)
        b = np.concatenate([-weight * np.asarray(g, dtype=np.float64), np.zeros(3)])
        # solve in units of the weight (well scaled whatever the mass)
        if cfg.force_bound == "total":
            res = linprog(np.ones(K * G), A_eq=A, b_eq=b / weight, bounds=(0, None), method="highs")
            if res.status != 0:
                return False, None
            total = float(res.fun) * weight
            return total <= cfg.max_total_force, total
        # minimise t, the largest normal force any one part presses with (plus a little of
        # the total so the solution is well defined): variables (λ, t)
        parts = np.unique(labels)
        member = (labels[None, :] == parts[:, None]).astype(np.float64)  # (J, K)
        A_ub = np.concatenate([np.repeat(member, G, axis=1), -np.ones((parts.size, 1))], axis=1)
        A_eq = np.concatenate([A, np.zeros((6, 1))], axis=1)
        cost = np.concatenate([np.full(K * G, 1e-3), [1.0]])
        res = linprog(cost, A_ub=A_ub, b_ub=np.zeros(parts.size), A_eq=A_eq, b_eq=b / weight, bounds=(0, None), method="highs")
        if res.status != 0:
            return False, None
        need = float(res.x[-1]) * weight
        return need <= cfg.max_part_force, need


def _tangents(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit tangents (K, 3) orthogonal to each unit normal."""
    ref = np.where(np.abs(n[:, :1]) < 0.9, np.array([[1.0, 0, 0]]), np.array([[0, 1.0, 0]]))
    t1 = np.cross(n, ref)
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    t2 = np.cross(n, t1)
    return t1, t2


def _thin(points: np.ndarray, idx: np.ndarray, voxel: float, cap: int) -> np.ndarray:
    """Keep the first index per ``voxel`` cell, then at most ``cap`` by farthest-point sampling."""
    if idx.size == 0:
        return idx
    keys = np.floor(points / voxel).astype(np.int64)
    _, first = np.unique(keys, axis=0, return_index=True)
    first = np.sort(first)
    idx, points = idx[first], points[first]
    if idx.size <= cap:
        return idx
    chosen = [0]
    d = np.linalg.norm(points - points[0], axis=1)
    for _ in range(cap - 1):
        j = int(np.argmax(d))
        chosen.append(j)
        d = np.minimum(d, np.linalg.norm(points - points[j], axis=1))
    return idx[np.sort(chosen)]
