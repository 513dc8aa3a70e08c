"""Generate ``shadowhand_right.urdf``: cmt's own URDF of the Shadow Dexterous Hand E-series.

The facts live in the tables below; the URDFs in the plugin's folder
(``plugins/hands/shadowhand/``) are their rendering and are committed so that loading the
hand needs no generation step. A maintainer tool, not installed with cmt. Regenerate after
editing a table, from a checkout::

    python tools/shadowhand/build_urdf.py

Conventions (those of the real hand's kinematic model):

- root link ``forearm``; the hand points along the forearm's +z, the palm faces −y, the
  thumb is on the +x side (right hand);
- 24 revolute joints WRJ2, WRJ1, FFJ4–FFJ1, MFJ4–MFJ1, RFJ4–RFJ1, LFJ5–LFJ1, THJ5–THJ1;
  positive J1–J3 flex the fingers towards the palm;
- fixed ``*tip`` links mark the fingertip ends of the distal phalanges.

Geometry: collision and visual geometry are built from boxes, cylinders and spheres only
(the visual primitives are the collision primitives), so yourdfpy, pytorch-kinematics
and SAPIEN all load the files without meshes.
Where the real hand's collision model is a mesh (forearm, knuckles, distal phalanges,
thumb proximal / middle / distal) the primitives were fitted to that mesh with
``fit_primitives.py`` (two-sided surface distance, results rounded to 0.1 mm); where the
real collision model is itself made of primitives (wrist, palm, proximal and middle
phalanges, little-finger metacarpal, thumb base and hub) the same sizes are used.
Inertia tensors are computed from the primitives (uniform density) for the link masses
of the table.

Two files are written from the same tables: ``shadowhand_right.urdf`` with collision
geometry only, which cmt and its simulators load, and ``shadowhand_right_visual.urdf``,
which adds a ``<visual>`` for every primitive, for renderers. The split exists because
SAPIEN 3 creates a render material for every primitive visual, which needs a rendering
(Vulkan) device: a URDF with primitive visuals cannot be loaded into a headless
``sapien.Scene([PhysxCpuSystem()])``. Viewers of the collision-only file can draw its
collision geometry (``yourdfpy.URDF.show(collision_geometry=True)``).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from cmt_core.hands.urdf_tools import rpy_matrix

#: the plugin folder the URDFs are written to (this file is tools/shadowhand/build_urdf.py)
PLUGIN_DIR = Path(__file__).resolve().parents[2] / "plugins" / "hands" / "shadowhand"

deg = math.radians

URDF_NAME = "shadowhand_right.urdf"  #: collision only: what cmt and its simulators load
VISUAL_URDF_NAME = "shadowhand_right_visual.urdf"  #: the same with visual primitives


# ============================================================================ tables
@dataclass(frozen=True)
class Shape:
    """One primitive in its link's frame. Lengths in metres, angles in radians.

    ``size``: box (x, y, z) full edges; cylinder (radius, length along local z);
    sphere (radius,).
    """

    kind: Literal["box", "cylinder", "sphere"]
    size: tuple[float, ...]
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Joint:
    name: str
    parent: str
    child: str
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    axis: tuple[float, float, float] | None = None  #: None for a fixed joint
    lower: float = 0.0
    upper: float = 0.0
    effort: float = 2.0  #: N·m
    velocity: float = 2.0  #: rad/s


ALONG_X = (0.0, math.pi / 2, 0.0)  #: rpy turning a cylinder's z axis onto x
ALONG_Y = (math.pi / 2, 0.0, 0.0)  #: rpy turning a cylinder's z axis onto y
_INTO = 0.001  #: m, how far touching palm blocks reach into their neighbour

#: Primitives per link (or per kind of finger link: knuckle, proximal, middle, distal).
SHAPES: dict[str, tuple[Shape, ...]] = {
    # forearm housing: a 135 mm cylinder with a ring bulge near the top (fitted), and the
    # wrist mount, a 70 mm cube turned 45° about y
    "forearm": (
        Shape("cylinder", (0.0673, 0.1828), (0.0, 0.0, 0.0914)),
        Shape("cylinder", (0.0726, 0.0227), (0.0, 0.0, 0.1503)),
        Shape("box", (0.07, 0.07, 0.07), (0.0, -0.01, 0.165), (0.0, math.pi / 4, 0.0)),
    ),
    # wrist: the WRJ2 hub along y, the two WRJ1 bosses along x and two side cheeks
    "wrist": (
        Shape("cylinder", (0.0135, 0.030), (0.0, 0.0, 0.0), ALONG_Y),
        Shape("cylinder", (0.011, 0.010), (-0.026, 0.0, 0.034), ALONG_X),
        Shape("cylinder", (0.011, 0.010), (0.031, 0.0, 0.034), ALONG_X),
        Shape("box", (0.027, 0.018, 0.010), (-0.021, 0.0, 0.011), (0.0, math.pi / 4, 0.0)),
        Shape("box", (0.027, 0.018, 0.010), (0.026, 0.0, 0.010), (0.0, -math.pi / 4, 0.0)),
    ),
    # palm: back plate, central block, the pads under the index finger and around the
    # thumb, the strip above the middle finger and the side towards the little finger.
    # Blocks that touch the back plate or the central block reach 1 mm into it (``_INTO``)
    # so that no face is shared: a shared face is inside the palm, not on its surface,
    # and must not receive surface samples. The outer surface is unchanged by this.
    "palm": (
        Shape("box", (0.062, 0.007, 0.090), (0.011, 0.0085, 0.042)),  # back plate, y 5..12 mm
        Shape("box", (0.036, 0.017 + _INTO, 0.090), (-0.002, -0.0035 + _INTO / 2, 0.042)),  # central block
        Shape("box", (0.026 + _INTO, 0.017 + _INTO, 0.010), (0.029 - _INTO / 2, -0.0035 + _INTO / 2, 0.082)),
        Shape("box", (0.026, 0.014, 0.018), (0.0265, -0.001, 0.070), (0.2, 0.0, 0.25)),
        Shape("box", (0.021, 0.027 + _INTO, 0.016), (0.0315, -0.0085 + _INTO / 2, 0.005)),  # thumb pulp side
        Shape("box", (0.022, 0.005, 0.032), (0.0125, -0.015, 0.013), (0.0, 0.0, -0.48)),  # thumb pulp centre
        Shape("box", (0.018, 0.024, 0.004 + _INTO), (0.011, 0.0, 0.089 - _INTO / 2)),  # above the middle finger
        Shape("box", (0.020 + _INTO, 0.024, 0.032), (-0.030 + _INTO / 2, 0.0, 0.013)),  # little-finger side
    ),
    # little-finger metacarpal, in the LFJ5 frame (tilted 55° about y)
    "lfmetacarpal": (Shape("box", (0.018, 0.024, 0.040), (0.026986, 0.0, 0.019), (0.0, deg(55), 0.0)),),
    # finger links, shared by FF, MF, RF, LF
    "knuckle": (Shape("cylinder", (0.008, 0.012), (0.0, 0.0, 0.0), ALONG_X),),  # fitted
    "proximal": (Shape("cylinder", (0.007, 0.040), (0.0, 0.0, 0.025)),),
    "middle": (
        Shape("cylinder", (0.007, 0.025), (0.0, 0.0, 0.0125)),
        Shape("sphere", (0.007,), (0.0, 0.0, 0.0)),
        Shape("sphere", (0.007,), (0.0, 0.0, 0.025)),
    ),
    "distal": (  # fitted: pad cylinder and rounded tip
        Shape("cylinder", (0.0081, 0.0172), (0.0, 0.0, 0.0144)),
        Shape("sphere", (0.0071,), (0.0, 0.001, 0.0252)),
    ),
    # thumb
    "thbase": (Shape("sphere", (0.011,)),),
    "thproximal": (  # fitted: base ball and a two-step shaft
        Shape("sphere", (0.0132,), (0.0, 0.0, 0.0009)),
        Shape("cylinder", (0.0120, 0.0160), (0.0, 0.0, 0.0069)),
        Shape("cylinder", (0.0100, 0.0157), (0.0, 0.0, 0.0222)),
    ),
    "thhub": (Shape("sphere", (0.010,)),),
    "thmiddle": (  # fitted (the tip ball centred in y: the mesh is symmetric in y)
        Shape("cylinder", (0.0100, 0.0120), (0.0, 0.0, 0.0149)),
        Shape("cylinder", (0.0105, 0.0193), (0.0, 0.0, 0.0286)),
        Shape("sphere", (0.0093,), (0.0, 0.0, 0.0324)),
    ),
    "thdistal": (  # fitted: pad cylinder and rounded tip
        Shape("cylinder", (0.0097, 0.0191), (0.0, 0.0006, 0.0189)),
        Shape("sphere", (0.0083,), (0.0, 0.0017, 0.0268)),
    ),
}

#: Link masses, kg (the real hand's; the distal phalanges without the tactile sensors).
MASSES: dict[str, float] = {
    "forearm": 3.0,
    "wrist": 0.1,
    "palm": 0.3,
    "lfmetacarpal": 0.030,
    "knuckle": 0.008,
    "proximal": 0.030,
    "middle": 0.017,
    "distal": 0.012,
    "thbase": 0.010,
    "thproximal": 0.040,
    "thhub": 0.005,
    "thmiddle": 0.020,
    "thdistal": 0.016,
}
TIP_MASS = 0.001  #: kg, the massless-in-spirit ``*tip`` marker links
MIN_INERTIA = 1e-9  #: kg·m², floor on principal moments (PhysX rejects zero inertia)

# -------------------------------------------------------------------- kinematics
J4 = (-deg(20), deg(20))  #: finger ab/adduction
J3 = (-deg(15), deg(90))  #: proximal flexion
J2 = (0.0, deg(90))  #: middle flexion
J1 = (0.0, deg(90))  #: distal flexion
PROXIMAL_LENGTH = 0.045  #: J3 → J2, m
MIDDLE_LENGTH = 0.025  #: J2 → J1, m
DISTAL_TIP = 0.026  #: J1 → fingertip marker, m
THUMB_TIP = 0.0275  #: THJ1 → thumb tip marker, m


def _finger(prefix: str, parent: str, knuckle_xyz, knuckle_rpy, j4_axis) -> list[Joint]:
    """The four joints and the tip of one finger (FF, MF, RF, LF)."""
    f, F = prefix.lower(), prefix.upper()
    return [
        Joint(f"{F}J4", parent, f"{f}knuckle", knuckle_xyz, knuckle_rpy, j4_axis, *J4),
        Joint(f"{F}J3", f"{f}knuckle", f"{f}proximal", (0.0, 0.0, 0.0), axis=(1, 0, 0), lower=J3[0], upper=J3[1]),
        Joint(f"{F}J2", f"{f}proximal", f"{f}middle", (0.0, 0.0, PROXIMAL_LENGTH), axis=(1, 0, 0), lower=J2[0], upper=J2[1]),
        Joint(f"{F}J1", f"{f}middle", f"{f}distal", (0.0, 0.0, MIDDLE_LENGTH), axis=(1, 0, 0), lower=J1[0], upper=J1[1]),
        Joint(f"{F}tip", f"{f}distal", f"{f}tip", (0.0, 0.0, DISTAL_TIP)),
    ]


#: Every joint, parents before children (this order is the pose order of the hand).
JOINTS: list[Joint] = [
    Joint("WRJ2", "forearm", "wrist", (0.0, -0.010, 0.21301), axis=(0, 1, 0), lower=-deg(30), upper=deg(10), effort=10.0),
    Joint("WRJ1", "wrist", "palm", (0.0, 0.0, 0.034), axis=(1, 0, 0), lower=-deg(40), upper=deg(28), effort=30.0),
    *_finger("FF", "palm", (0.033, 0.0, 0.095), (0.0, 0.0, 0.0), (0, -1, 0)),
    *_finger("MF", "palm", (0.011, 0.0, 0.099), (0.0, 0.0, 0.0), (0, -1, 0)),
    *_finger("RF", "palm", (-0.011, 0.0, 0.095), (0.0, 0.0, 0.0), (0, 1, 0)),
    # the little finger sits on a metacarpal that cups the palm (LFJ5, axis tilted 55°)
    Joint("LFJ5", "palm", "lfmetacarpal", (-0.033, 0.0, 0.02071), (0.0, -deg(55), 0.0), (1, 0, 0), 0.0, deg(45)),
    *_finger("LF", "lfmetacarpal", (0.05397275, 0.0, 0.03779463), (0.0, deg(55), 0.0), (0, 1, 0)),
    # thumb: base rotation (THJ5), then two ab/adduction-like and two flexion joints
    Joint("THJ5", "palm", "thbase", (0.034, -0.00858, 0.029), (-math.pi / 4, 0.0, -math.pi / 2), (0, 0, -1),
          -deg(60), deg(60), effort=5.0, velocity=4.0),
    Joint("THJ4", "thbase", "thproximal", (0.0, 0.0, 0.0), axis=(0, 1, 0), lower=0.0, upper=deg(70), effort=3.0, velocity=4.0),
    Joint("THJ3", "thproximal", "thhub", (0.0, 0.0, 0.038), axis=(0, 1, 0), lower=-deg(12), upper=deg(12), velocity=4.0),
    Joint("THJ2", "thhub", "thmiddle", (0.0, 0.0, 0.0), axis=(1, 0, 0), lower=-deg(40), upper=deg(40)),
    Joint("THJ1", "thmiddle", "thdistal", (0.0, 0.0, 0.032), axis=(1, 0, 0), lower=-deg(15), upper=deg(90),
          effort=1.0, velocity=4.0),
    Joint("THtip", "thdistal", "thtip", (0.0, 0.0, THUMB_TIP)),
]


def link_kind(link: str) -> str:
    """Table key of a link: ``ffproximal`` → ``proximal``; ``fftip`` → ``tip``."""
    for kind in ("knuckle", "proximal", "middle", "distal", "tip"):
        if link[:2] in ("ff", "mf", "rf", "lf") and link[2:] == kind:
            return kind
    if link == "thtip":
        return "tip"
    return link


# ============================================================================ writing
#: magnitudes below this are round-off of zero (e.g. products of inertia of symmetric links),
#: written as 0 so the file does not change with the numpy/BLAS version that computed it
_ZERO = 1e-15


def _num(v: float) -> str:
    if abs(v) < _ZERO:
        return "0"
    s = f"{v:.10g}"
    return "0" if s in ("-0", "0") else s


def _vec(v) -> str:
    return " ".join(_num(float(x)) for x in v)




def _volume_and_inertia(s: Shape) -> tuple[float, np.ndarray]:
    """Volume (m³) and inertia per unit density about the shape's centre, link axes."""
    if s.kind == "box":
        a, b, c = s.size
        v = a * b * c
        i = v / 12 * np.diag([b * b + c * c, a * a + c * c, a * a + b * b])
    elif s.kind == "cylinder":
        r, h = s.size
        v = math.pi * r * r * h
        i = v * np.diag([(3 * r * r + h * h) / 12, (3 * r * r + h * h) / 12, r * r / 2])
    else:
        (r,) = s.size
        v = 4 / 3 * math.pi * r**3
        i = v * 0.4 * r * r * np.eye(3)
    R = rpy_matrix(s.rpy)
    return v, R @ i @ R.T


def inertial(shapes: tuple[Shape, ...], mass: float) -> tuple[np.ndarray, np.ndarray]:
    """Centre of mass (3,) and inertia tensor (3, 3) about it of ``shapes`` with ``mass``.

    Uniform density over the summed primitive volumes (overlaps counted twice: fine for
    an estimate).
    """
    vols, inertias = zip(*(_volume_and_inertia(s) for s in shapes))
    vols = np.asarray(vols)
    centres = np.asarray([s.xyz for s in shapes], dtype=float)
    com = (vols[:, None] * centres).sum(0) / vols.sum()
    total = np.zeros((3, 3))
    for v, i, c in zip(vols, inertias, centres):
        d = c - com
        total += i + v * (d @ d * np.eye(3) - np.outer(d, d))
    total *= mass / vols.sum()
    w, V = np.linalg.eigh(total)
    total = V @ np.diag(np.maximum(w, MIN_INERTIA)) @ V.T
    return com, total


def _geometry(parent: ET.Element, s: Shape) -> None:
    ET.SubElement(parent, "origin", xyz=_vec(s.xyz), rpy=_vec(s.rpy))
    geom = ET.SubElement(parent, "geometry")
    if s.kind == "box":
        ET.SubElement(geom, "box", size=_vec(s.size))
    elif s.kind == "cylinder":
        ET.SubElement(geom, "cylinder", radius=_num(s.size[0]), length=_num(s.size[1]))
    else:
        ET.SubElement(geom, "sphere", radius=_num(s.size[0]))


def _link(robot: ET.Element, name: str, visuals: bool) -> None:
    kind = link_kind(name)
    link = ET.SubElement(robot, "link", name=name)
    shapes = SHAPES.get(kind, ())
    inert = ET.SubElement(link, "inertial")
    if shapes:
        com, I = inertial(shapes, MASSES[kind])
        mass = MASSES[kind]
    else:
        com, I, mass = np.zeros(3), MIN_INERTIA * np.eye(3), TIP_MASS
    ET.SubElement(inert, "origin", xyz=_vec(com), rpy="0 0 0")
    ET.SubElement(inert, "mass", value=_num(mass))
    ET.SubElement(
        inert, "inertia",
        ixx=_num(I[0, 0]), ixy=_num(I[0, 1]), ixz=_num(I[0, 2]), iyy=_num(I[1, 1]), iyz=_num(I[1, 2]), izz=_num(I[2, 2]),
    )
    for s in shapes if visuals else ():
        _geometry(ET.SubElement(link, "visual"), s)
    for s in shapes:
        _geometry(ET.SubElement(link, "collision"), s)


def build_tree(visuals: bool = False) -> ET.ElementTree:
    """The URDF as an element tree; ``visuals`` adds a ``<visual>`` for every primitive."""
    robot = ET.Element("robot", name="shadowhand_right")
    robot.append(ET.Comment(
        " Generated by tools/shadowhand/build_urdf.py from its tables; do not edit by hand. "
    ))
    links = ["forearm"] + [j.child for j in JOINTS]
    if len(set(links)) != len(links):
        raise ValueError("a link is the child of two joints")
    for name in links:
        _link(robot, name, visuals)
    for j in JOINTS:
        if j.parent not in links:
            raise ValueError(f"joint {j.name}: unknown parent {j.parent}")
        joint = ET.SubElement(robot, "joint", name=j.name, type="fixed" if j.axis is None else "revolute")
        ET.SubElement(joint, "parent", link=j.parent)
        ET.SubElement(joint, "child", link=j.child)
        ET.SubElement(joint, "origin", xyz=_vec(j.xyz), rpy=_vec(j.rpy))
        if j.axis is not None:
            ET.SubElement(joint, "axis", xyz=_vec(j.axis))
            ET.SubElement(
                joint, "limit", lower=_num(j.lower), upper=_num(j.upper), effort=_num(j.effort), velocity=_num(j.velocity)
            )
            ET.SubElement(joint, "dynamics", damping="0.1")
    tree = ET.ElementTree(robot)
    ET.indent(tree, space="  ")
    return tree


def write(path: str | Path | None = None, *, visuals: bool = False) -> Path:
    """Write the URDF (default: into the plugin's folder, named by ``visuals``) and return its path."""
    if path is None:
        path = PLUGIN_DIR / (VISUAL_URDF_NAME if visuals else URDF_NAME)
    path = Path(path)
    text = ET.tostring(build_tree(visuals).getroot(), encoding="unicode", xml_declaration=False)
    path.write_text('<?xml version="1.0"?>\n' + text + "\n")
    return path


if __name__ == "__main__":
    print(write())
    print(write(visuals=True))
