"""The SAPIEN backend: PhysX on the CPU, one fresh scene per trial.

Per grasp: the lift squeeze (:mod:`cmt_core.sim.squeeze`) gives the joints' position
targets. Per trial ``t`` of the protocol (:mod:`cmt_core.sim.protocols`), a new scene
(``sapien.Scene([PhysxCpuSystem()])``, no render system, gravity (0, 0, −9.8)) holds

- the hand, from its URDF mounted on a virtual 6-DoF arm (:mod:`.mounting`) whose fixed
  base sits at the grasp's root pose rotated by ``R_t``; every joint is PD-driven (force
  mode), hand joints matched **by name** to the hand model's full joint dict (mimic joints
  are real driven joints here); gravity is off for the hand links (the arm stands in for a
  gravity-compensated robot) and all hand links share one collision ignore-group, so the
  hand never collides with itself;
- the object, a dynamic body made of convex parts (:mod:`.decomposition`: the user's own
  pieces when given), placed at ``R_t`` with uniform density and the friction below.

Timeline (one protocol step = 1/60 s = ``substeps`` physics steps of ``timestep``):
``squeeze_steps`` with gravity off for the object (the fingers close on their squeezed
targets), then gravity on; ``lift`` raises the arm's target linearly by 10 cm over
``lift_steps`` and holds ``hold_steps``; ``six_directions`` holds ``hold_steps`` with the
hand fixed; gravity is the protocol's ``gravity``. The displacement is the motion of the
object's origin in the hand root's frame between the start and the end of the trial, the
rotation the angle the object turned in that frame; a trial holds when the displacement is
below the protocol's ``max_displacement``, the rotation below ``max_rotation`` (when set) and,
with ``contact_at_end``, a hand link still touches the object at the end. A trial stops early once that motion exceeds
``LOST_DISTANCE`` (10 cm: the object has fallen; its displacement is then the one at that
moment, and the trial fails).

Constants (:class:`SapienConfig`), and why:

- object physics (:mod:`cmt_core.sim.physics`): a fixed mass of 0.1 kg (``mass``; with
  ``mass=None`` the ``density`` 500 kg/m³ sets it) and friction μ = 0.6 (static = dynamic),
  restitution 0; the same μ and mass as the geometry backend. With a fixed mass, the convex
  pieces get the density that gives exactly that mass.
- hand joints: stiffness 100 N·m/rad, damping 2 N·m·s/rad, force limit 10 N·m, armature
  2·10⁻⁴ kg·m² on every revolute hand joint (prismatic hand joints 1000 N/m, 10 N·s/m, no
  armature). With the 2 mm squeeze this presses each fingertip on a small box with a few
  newtons: a firm robot grip, and the range the geometry backend's force bound assumes.
- why the armature: PhysX solves a joint drive implicitly, in the same iterative solve as
  the contacts. When a link's joint-space inertia is tiny (finger links of a few grams;
  MANO's export adds light Euler-chain links) a drive pressing on a contact delivers only a
  small fraction of ``stiffness × error``, in proportion to the link's inertia and
  1/timestep, whatever the solver iterations; fingers then give way under contact like soft
  springs and heavier objects slip out during the lift. An armature (reflected rotor
  inertia; the value is the MuJoCo Menagerie Shadow Hand's) makes the drive's share of the
  joint-space inertia large enough that the contact receives the drive's torque, and slows
  the fingers only slightly (time constant about damping / stiffness).
- virtual arm: 2·10⁴ N/m and 2·10² N·s/m (prismatic), 2·10³ N·m/rad and 20 N·m·s/rad (revolute),
  stiff enough that a hand under a 0.5 kg load sags well under a millimetre.
- timestep 1/240 s (4 substeps per protocol step), 20 position / 2 velocity solver
  iterations: finer steps or more iterations hardly change the verdicts, coarser ones hold
  less often. Contact offset 2 mm, rest offset 0.
- object depenetration speed 0.01 m/s during the squeeze, 0.1 m/s from gravity on: a grasp
  found on the mesh starts a little inside the physics pieces (its own slight penetration,
  plus CoACD hulls lying outside the mesh), and a fast depenetration during the squeeze
  pushes the light object out of the hand before the fingers close. A low cap for the whole
  trial also softens the contacts that hold the object, hence the two phases.

docs/simulation.md (why the SAPIEN constants) gives the measurements behind these values.

A grasp whose penetration exceeds ``max_penetration`` fails every trial anyway; unless
``simulate_penetrating`` is set it is not simulated (its displacements are ``None``).
"""

from __future__ import annotations

import os
import shutil
import tempfile
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import torch

from cmt_core.sim.base import DEFAULT_MAX_PENETRATION, GraspSimulator
from cmt_core.sim.protocols import GRAVITY, STEP_DT, trial_rotations
from cmt_core.sim.result import GraspResult
from cmt_core.sim.physics import DEFAULT_DENSITY, DEFAULT_FRICTION, DEFAULT_MASS
from cmt_core.sim.squeeze import squeeze_joints, squeeze_joints_dexgraspnet

from .decomposition import DecompositionSettings, depth_inside, hull_planes, object_pieces
from .mounting import PRISMATIC, REVOLUTE, VIRTUAL_JOINTS, mounted_urdf

LOST_DISTANCE = 0.10  #: m; a trial stops early once the object is this far from its start in the hand
HAND_GROUPS = [1, 1, 1, 0]  #: hand links: one shared ignore bit (g2) → no self-collision
OBJECT_GROUPS = [1, 1, 0, 0]


def import_sapien():
    """``import sapien`` without its warning about a missing system Vulkan library: cmt
    builds CPU-physics scenes with no render system, so Vulkan is never used."""
    import warnings

    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*libvulkan.*")
        import sapien
    return sapien


@dataclass(frozen=True)
class SapienConfig:
    friction: float = DEFAULT_FRICTION
    restitution: float = 0.0
    mass: float | None = DEFAULT_MASS  #: kg, fixed object mass; None: ``density`` × volume
    density: float = DEFAULT_DENSITY  #: kg/m³
    joint_stiffness: float = 100.0  #: N·m/rad
    joint_damping: float = 2.0
    joint_force_limit: float = 10.0
    joint_armature: float = 2e-4  #: kg·m², added to every revolute hand joint's inertia (see above)
    prismatic_joint_stiffness: float = 1000.0  #: N/m, hand joints that slide
    prismatic_joint_damping: float = 10.0
    arm_stiffness: float = 2e4  #: N/m, virtual prismatic joints
    arm_damping: float = 2e2
    arm_rot_stiffness: float = 2e3  #: N·m/rad, virtual revolute joints
    arm_rot_damping: float = 20.0
    arm_force_limit: float = 1e4
    timestep: float = 1.0 / 240.0  #: s, physics step
    solver_position_iterations: int = 20
    solver_velocity_iterations: int = 2
    contact_offset: float = 0.002  #: m
    rest_offset: float = 0.0
    squeeze_depenetration_velocity: float = 0.01  #: m/s, object, during the squeeze (module docstring)
    max_depenetration_velocity: float = 0.1  #: m/s, object, from gravity on
    max_penetration: float = DEFAULT_MAX_PENETRATION  #: m
    simulate_penetrating: bool = False  #: also run physics for grasps that fail on penetration
    decomposition: DecompositionSettings = field(default_factory=DecompositionSettings)

    @property
    def substeps(self) -> int:
        return max(1, int(round(STEP_DT / self.timestep)))


class SapienSimulator(GraspSimulator):
    """Physics verdicts in SAPIEN 3 (PhysX 5, CPU)."""

    name = "sapien"

    def __init__(self, config: SapienConfig | None = None, **overrides):
        cfg = replace(config or SapienConfig(), **overrides)
        super().__init__(max_penetration=cfg.max_penetration, density=cfg.density, mass=cfg.mass, friction=cfg.friction)
        self.config = cfg
        self._mounts: dict[str, tuple[Path, str]] = {}
        self._builders: dict[str, object] = {}

    # ------------------------------------------------------------------ set-up
    def prepare_object(self, geometry) -> "PhysicsObject":
        parts, source = object_pieces(geometry, self.config.decomposition)
        planes = hull_planes(parts)
        volume = float(sum(_hull_volume(p) for p in parts))
        density = self.config.density if self.config.mass is None else self.config.mass / max(volume, 1e-12)
        return PhysicsObject([np.asarray(p, dtype=np.float32) for p in parts], planes, source, density, density * volume)

    def mount(self, hand) -> tuple[Path, str]:
        """(mounted URDF, root link) of ``hand``, exporting a URDF when the hand has none."""
        urdf = hand.urdf_path()
        if urdf is None:
            key = f"export:{hand.name}:{id(hand)}"
            if key not in self._mounts:
                out = Path(tempfile.mkdtemp(prefix=f"cmt_{hand.name}_urdf_"))
                got = hand.export_urdf(out)
                if got is None:
                    shutil.rmtree(out, ignore_errors=True)
                    raise RuntimeError(
                        f"hand {hand.name!r} has no URDF (urdf_path() and export_urdf(dir) are None); "
                        "it cannot be simulated in SAPIEN (use --simulator geometry)"
                    )
                path = Path(got)
                if not path.is_file():
                    raise RuntimeError(f"{hand.name}.export_urdf({out}) returned {path}, which is not a URDF file")
                self._mounts[key] = _mounted(path)
            return self._mounts[key]
        if urdf not in self._mounts:
            self._mounts[urdf] = _mounted(urdf)
        return self._mounts[urdf]

    # ------------------------------------------------------------------ one grasp
    def evaluate_grasp(self, hand, pose, geometry, obj, protocol, seed) -> GraspResult:
        mount, root = self.mount(hand)
        with torch.no_grad():
            state = hand.forward(pose)
        measures = geometry.measure(hand, state, 0)
        physics_pen = float(depth_inside(state.surface_points[0].double().cpu().numpy(), obj.planes).max())
        squeeze = squeeze_joints_dexgraspnet if protocol.squeeze_rule == "dexgraspnet" else squeeze_joints
        sq = squeeze(hand, pose, geometry, select=protocol.squeeze_select, push=protocol.squeeze_push)
        start = urdf_joint_targets(hand, pose[0, 9:])
        target = urdf_joint_targets(hand, sq.joints[0])
        T_hand = hand.root_transform(pose)[0].detach().double().cpu().numpy()
        held, disp, max_disp, contacts, turns, end_contacts = [], [], [], [], [], []
        about = {
            "convex_parts": len(obj.parts),
            "collision_source": obj.source,
            "physics_mass": obj.mass,
            "penetration_physics_geometry": physics_pen,
            # > 0: the hand starts deeper inside the physics pieces than inside the mesh the
            # penetration gate checks (CoACD hulls lie outside a non-convex mesh)
            "physics_geometry_deeper_by": physics_pen - measures["penetration_hand_in_object"],
        }
        rotations = trial_rotations(protocol, seed)
        if measures["penetration"] > self.max_penetration and not self.config.simulate_penetrating:
            # every trial fails on penetration alone: do not spend physics on it
            n = len(rotations)
            return self.finish(
                outcomes=[False] * n, displacements=[None] * n, measures=measures, contacts=0,
                protocol=protocol, seed=seed, geometry=geometry,
                extras={"skipped": "penetration above max_penetration; not simulated", **about},
            )
        for R in rotations:
            out = self._trial(mount, root, start, target, obj, R, T_hand, protocol)
            ok = not out["lost"] and out["displacement"] < protocol.max_displacement
            if protocol.max_rotation is not None:
                ok = ok and out["rotation"] < protocol.max_rotation
            if protocol.contact_at_end:
                ok = ok and out["end_contacts"] > 0
            held.append(ok)
            disp.append(out["displacement"])
            max_disp.append(out["max_displacement"])
            contacts.append(out["contacts"])
            turns.append(out["rotation"])
            end_contacts.append(out["end_contacts"])
        return self.finish(
            outcomes=held,
            displacements=disp,
            measures=measures,
            contacts=int(round(float(np.median(contacts)))) if contacts else 0,
            protocol=protocol,
            seed=seed,
            geometry=geometry,
            extras={
                "max_displacements": max_disp,
                "rotations": turns,
                "contacts_per_trial": contacts,
                "contacts_at_end": end_contacts,
                "squeeze_points": sq.selected[0],
                "squeeze_motion": sq.mean_motion[0],
                "object_mass": geometry.mass,
                **about,
            },
        )

    # ------------------------------------------------------------------ one trial
    def _trial(self, mount, root, start, target, obj, R, T_hand, protocol) -> dict:
        scene = self.build_scene(mount, root, start, target, obj, R, T_hand, gravity=protocol.gravity)
        return self._run(scene, protocol)

    def build_scene(self, mount, root, start, target, obj, R, T_hand, gravity: float = GRAVITY) -> "TrialScene":
        """A fresh scene: hand at joint values ``start`` driven to ``target`` (both by name),
        root at ``R @ T_hand``, object at ``R``; nothing stepped yet.

        ``obj``: a :class:`PhysicsObject` (or a list of convex parts' vertices, given
        ``config.density``)."""
        if not isinstance(obj, PhysicsObject):
            obj = PhysicsObject([np.asarray(p, dtype=np.float32) for p in obj], [], "given", self.config.density, float("nan"))
        sapien = import_sapien()
        cfg = self.config
        sapien.physx.set_scene_config(
            gravity=np.array([0.0, 0.0, -float(gravity)], dtype=np.float32),
            bounce_threshold=2.0,
            enable_pcm=True,
            enable_tgs=True,
            enable_ccd=False,
            enable_enhanced_determinism=True,
            enable_friction_every_iteration=True,
            cpu_workers=0,
        )
        sapien.physx.set_body_config(
            solver_position_iterations=cfg.solver_position_iterations,
            solver_velocity_iterations=cfg.solver_velocity_iterations,
            sleep_threshold=1e-5,
        )
        sapien.physx.set_shape_config(contact_offset=cfg.contact_offset, rest_offset=cfg.rest_offset)
        scene = sapien.Scene([sapien.physx.PhysxCpuSystem()])
        scene.set_timestep(cfg.timestep)
        material = sapien.physx.PhysxMaterial(cfg.friction, cfg.friction, cfg.restitution)

        builder = self._builders.get(str(mount))
        if builder is None:  # parse the URDF once; the builder makes fresh links per scene
            loader = scene.create_urdf_loader()
            loader.fix_root_link = True
            loader.set_material(cfg.friction, cfg.friction, cfg.restitution)
            builder = loader.load_file_as_articulation_builder(str(mount))
            self._builders[str(mount)] = builder
        builder.set_scene(scene)
        art = builder.build(fix_root_link=True, build_mimic_joints=False)
        W = np.eye(4)
        W[:3, :3] = R
        base = W @ T_hand  # world pose of the mount base = of the hand root at the start
        art.set_root_pose(sapien.Pose(base.astype(np.float32)))
        art.set_solver_position_iterations(cfg.solver_position_iterations)
        art.set_solver_velocity_iterations(cfg.solver_velocity_iterations)
        hand_links = []
        for link in art.get_links():
            link.disable_gravity = True
            for shape in link.get_collision_shapes():
                shape.set_collision_groups(HAND_GROUPS)
                shape.set_physical_material(material)
            if not link.name.startswith("cmt_mount_"):
                hand_links.append(link)
        joints = art.get_active_joints()
        names = [j.name for j in joints]
        missing = [n for n in names if n not in VIRTUAL_JOINTS and n not in start]
        if missing:
            raise RuntimeError(f"URDF joints {missing} get no value from the hand model's joint dict")
        qpos = np.array([0.0 if n in VIRTUAL_JOINTS else start[n] for n in names], dtype=np.float32)
        art.set_qpos(qpos)
        art.set_qvel(np.zeros_like(qpos))
        for j, n in zip(joints, names):
            if n in PRISMATIC:
                j.set_drive_properties(cfg.arm_stiffness, cfg.arm_damping, cfg.arm_force_limit, "force")
                j.set_drive_target(0.0)
            elif n in REVOLUTE:
                j.set_drive_properties(cfg.arm_rot_stiffness, cfg.arm_rot_damping, cfg.arm_force_limit, "force")
                j.set_drive_target(0.0)
            else:
                if j.type == "prismatic":
                    j.set_drive_properties(cfg.prismatic_joint_stiffness, cfg.prismatic_joint_damping, cfg.joint_force_limit, "force")
                else:
                    j.set_drive_properties(cfg.joint_stiffness, cfg.joint_damping, cfg.joint_force_limit, "force")
                    j.set_armature(np.full(j.dof, cfg.joint_armature, dtype=np.float32))
                j.set_drive_target(float(target[n]))
            j.set_drive_velocity_target(0.0)
        prismatic = [joints[names.index(n)] for n in PRISMATIC]

        body = sapien.physx.PhysxRigidDynamicComponent()
        for verts in obj.parts:
            shape = sapien.physx.PhysxCollisionShapeConvexMesh(verts, np.ones(3, dtype=np.float32), material)
            shape.set_density(float(obj.density))
            shape.set_collision_groups(OBJECT_GROUPS)
            body.attach(shape)
        body.set_max_depenetration_velocity(cfg.squeeze_depenetration_velocity)
        body.disable_gravity = True
        entity = sapien.Entity()
        entity.name = "object"
        entity.add_component(body)
        entity.set_pose(sapien.Pose(W.astype(np.float32)))
        scene.add_entity(entity)

        return TrialScene(scene, art, body, entity, art.find_link_by_name(root), hand_links, prismatic, base)

    def _run(self, ts: "TrialScene", protocol) -> dict:
        cfg = self.config
        scene, body, entity, hand_root, prismatic, base = ts.scene, ts.body, ts.entity, ts.hand_root, ts.prismatic, ts.base
        link_names = {l.entity.name for l in ts.hand_links}

        def relative_pose() -> tuple[np.ndarray, np.ndarray]:
            """Object origin and orientation in the hand root's frame."""
            h = hand_root.entity_pose.to_transformation_matrix()
            o = entity.pose.to_transformation_matrix()
            return h[:3, :3].T @ (o[:3, 3] - h[:3, 3]), h[:3, :3].T @ o[:3, :3]

        def relative() -> np.ndarray:
            return relative_pose()[0]

        # the timeline: (steps, called before each step) per phase; gravity on after the squeeze
        up = base[:3, :3].T @ np.array([0.0, 0.0, protocol.lift_height])  # world +z in the base frame

        def raise_arm(s: int) -> None:
            f = (s + 1) / protocol.lift_steps
            for j, v in zip(prismatic, up * f):
                j.set_drive_target(float(v))

        phases = [("squeeze", protocol.squeeze_steps, None)]
        if protocol.lift_steps:
            phases.append(("lift", protocol.lift_steps, raise_arm))
        phases.append(("hold", protocol.hold_steps, None))

        rel0, rot0 = relative_pose()
        worst, contacts, lost = 0.0, 0, False
        for phase, steps, on_step in phases:
            if phase != "squeeze":
                body.disable_gravity = False
                body.set_max_depenetration_velocity(cfg.max_depenetration_velocity)
                body.wake_up()
            for s in range(steps):
                if on_step is not None:
                    on_step(s)
                for _ in range(cfg.substeps):
                    scene.step()
                d = float(np.linalg.norm(relative() - rel0))
                worst = max(worst, d) if np.isfinite(d) else float("inf")
                if worst > LOST_DISTANCE:  # fallen (or diverged): the trial is decided
                    lost = True
                    break
            if phase == "squeeze":
                contacts = _touching_links(scene, link_names)
            if lost:
                break
        rel1, rot1 = relative_pose()
        final = float(np.linalg.norm(rel1 - rel0))
        cos = (np.trace(rot0.T @ rot1) - 1.0) / 2.0
        turn = float(np.arccos(np.clip(cos, -1.0, 1.0))) if np.isfinite(cos) else float("inf")
        return {
            "displacement": final if np.isfinite(final) else float("inf"),
            "rotation": turn,
            "end_contacts": 0 if lost else _touching_links(scene, link_names),
            "max_displacement": worst,
            "contacts": contacts,
            "lost": lost,
        }


@dataclass
class PhysicsObject:
    """The object as the physics sees it (what :meth:`SapienSimulator.prepare_object` returns)."""

    parts: list  #: (V_k, 3) float32 vertices of each convex piece
    planes: list  #: (F_k, 4) hull plane equations of each piece (for the penetration report)
    source: str  #: where the pieces come from (:func:`.decomposition.object_pieces`)
    density: float  #: kg/m³ given to every piece
    mass: float  #: kg, the physics body's mass (density × the pieces' volume)


def _hull_volume(vertices: np.ndarray) -> float:
    from scipy.spatial import ConvexHull

    return float(ConvexHull(np.asarray(vertices, dtype=np.float64)).volume)


@dataclass
class TrialScene:
    """Handles of one trial's scene (see :meth:`SapienSimulator.build_scene`)."""

    scene: object
    articulation: object
    body: object  #: the object's PhysxRigidDynamicComponent
    entity: object  #: the object's entity
    hand_root: object  #: the hand's root link
    hand_links: list  #: every hand link (not the virtual arm's)
    prismatic: list  #: the arm's x, y, z joints
    base: np.ndarray  #: (4, 4) world pose of the arm's base


def _touching_links(scene, link_names: set[str]) -> int:
    """Number of hand links in contact with the object (a contact point with impulse or
    within 0.5 mm)."""
    touching = set()
    for c in scene.get_contacts():
        a, b = (x.entity.name if x.entity is not None else "" for x in c.bodies)
        if a == "object":
            other = b
        elif b == "object":
            other = a
        else:
            continue
        if other not in link_names:
            continue
        if any(np.linalg.norm(p.impulse) > 0 or p.separation < 5e-4 for p in c.points):
            touching.add(other)
    return len(touching)


def _mounted(path) -> tuple[Path, str]:
    for attempt in range(3):  # parallel workers may race on the shared URDF cache
        try:
            return mounted_urdf(path)
        except FileNotFoundError:
            if attempt == 2:
                raise
    raise AssertionError("unreachable")


def urdf_joint_targets(hand, joints: torch.Tensor) -> dict[str, float]:
    """Every URDF joint's value by name for (D,) joint values of ``hand``
    (:meth:`~cmt_core.hands.model.HandModel.urdf_joint_values`: a URDF hand's mimic joints
    included, an exported URDF's own joints for a hand such as MANO)."""
    out = hand.urdf_joint_values(joints.detach())
    if not isinstance(out, dict):
        raise TypeError(f"{hand.name}.urdf_joint_values returned {type(out).__name__}, expected a dict of joint values")
    return {str(k): float(v) for k, v in out.items()}
