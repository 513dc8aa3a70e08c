"""Write ``inspire_right.urdf``: the project's own URDF of the Inspire RH56 right hand.

A maintainer tool, not installed with cmt. Run it from a checkout after editing a table
below (the URDF, in ``plugins/hands/inspire/``, is a committed artefact)::

    python tools/inspire/build_urdf.py          # rewrites plugins/hands/inspire/inspire_right.urdf
    python tools/inspire/build_urdf.py --check  # exit 1 if the file is out of date

Kinematics: the real hand's links, joints and frames. Root ``base``; ``hand_base_link``
(the palm) hangs from it by a fixed rotation; six actuated joints (thumb yaw and pitch,
index, middle, ring, pinky) and six mimic joints that the hand's linkages drive (each
finger's intermediate joint from its proximal joint, the thumb's intermediate and distal
joints from its pitch joint). Joint origins, axes, limits, mimic ratios and link masses are
facts of the real hand, re-expressed here from its published description.

Geometry: boxes, cylinders and spheres only (so yourdfpy, pytorch-kinematics and SAPIEN
all load it), the same primitives as collision and visual geometry, fitted to the real
links' meshes by ``fit_primitives.py`` (whose printout is the ``GEOMETRY`` table).
Inertia tensors are computed from the primitives with each link's real mass.

Links added to the real hand's, all fixed:

- ``wrist_mount``: a child of ``hand_base_link`` at its origin, carrying the primitives of
  the wrist flange and wrist (the part of the real palm link above the palm proper), so that
  the description can leave it out of the canonical palm part: it collides but carries no
  surface points, which keeps those points and the palm's part centre on the palm;
- ``<finger>_distal`` (index, middle, ring, pinky): a child of ``<finger>_intermediate``,
  ``SPLIT_FRACTION`` of the way from the intermediate joint to the tip, carrying the distal
  half of that phalanx's primitives (so the plugin can label that half the canonical distal
  part; see the package docstring);
- ``<finger>_tip`` (thumb, index, middle, ring, pinky): at the fingertip pad, no geometry.
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from cmt_core.hands.urdf_tools import rpy_matrix

#: the plugin folder the URDF is written to (this file is tools/inspire/build_urdf.py)
PLUGIN_DIR = Path(__file__).resolve().parents[2] / "plugins" / "hands" / "inspire"
OUTPUT = PLUGIN_DIR / "inspire_right.urdf"

#: where the intermediate phalanx of a finger is cut into middle and distal halves, as a
#: fraction of the distance from its joint to the tip end of the link
SPLIT_FRACTION = 0.5


# ----------------------------------------------------------------------------- records
@dataclass(frozen=True)
class Box:
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float]
    size: tuple[float, float, float]


@dataclass(frozen=True)
class Cylinder:
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float]
    radius: float
    length: float  #: along the primitive's z axis


@dataclass(frozen=True)
class Sphere:
    xyz: tuple[float, float, float]
    radius: float
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Joint:
    name: str
    parent: str
    child: str
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    limits: tuple[float, float] | None = None  #: radians; None for a fixed joint
    axis: tuple[float, float, float] = (0.0, 0.0, 1.0)
    mimic: tuple[str, float, float] | None = None  #: (source joint, multiplier, offset)

    @property
    def type(self) -> str:
        return "fixed" if self.limits is None else "revolute"


# ----------------------------------------------------------------------------- facts
#: the real hand's joints (origins in the parent link's frame, metres / radians)
REAL_JOINTS: tuple[Joint, ...] = (
    Joint("base_joint", "base", "hand_base_link", (0, 0, 0), (-1.57079, 0, 3.14159)),
    # thumb: yaw (opposition) then pitch; intermediate and distal follow pitch
    Joint("thumb_proximal_yaw_joint", "hand_base_link", "thumb_proximal_base",
          (-0.01696, -0.0691, -0.02045), (1.5708, -1.5708, 0), (0.0, 1.308), axis=(0, 0, -1)),
    Joint("thumb_proximal_pitch_joint", "thumb_proximal_base", "thumb_proximal",
          (-0.0088099, 0.010892, -0.00925), (1.5708, 0, 2.8587), (0.0, 0.6)),
    Joint("thumb_intermediate_joint", "thumb_proximal", "thumb_intermediate",
          (0.04407, 0.034553, -0.0008), limits=(0.0, 0.8), mimic=("thumb_proximal_pitch_joint", 1.334, 0.0)),
    Joint("thumb_distal_joint", "thumb_intermediate", "thumb_distal",
          (0.020248, 0.010156, -0.0012), limits=(0.0, 0.4), mimic=("thumb_proximal_pitch_joint", 0.667, 0.0)),
    # fingers: proximal joint on the palm, intermediate joint follows it
    Joint("index_proximal_joint", "hand_base_link", "index_proximal",
          (0.00028533, -0.13653, -0.032268), (-3.1067, 0, 0), (0.0, 1.47)),
    Joint("index_intermediate_joint", "index_proximal", "index_intermediate",
          (-0.0026138, 0.032026, -0.001), limits=(-0.04545, 1.56), mimic=("index_proximal_joint", 1.06399, -0.04545)),
    Joint("middle_proximal_joint", "hand_base_link", "middle_proximal",
          (0.00028533, -0.1371, -0.01295), (-3.1416, 0, 0), (0.0, 1.47)),
    Joint("middle_intermediate_joint", "middle_proximal", "middle_intermediate",
          (-0.0024229, 0.032041, -0.001), limits=(-0.04545, 1.56), mimic=("middle_proximal_joint", 1.06399, -0.04545)),
    Joint("ring_proximal_joint", "hand_base_link", "ring_proximal",
          (0.00028533, -0.13691, 0.0062872), (3.0892, 0, 0), (0.0, 1.47)),
    Joint("ring_intermediate_joint", "ring_proximal", "ring_intermediate",
          (-0.0024229, 0.032041, -0.001), limits=(-0.04545, 1.56), mimic=("ring_proximal_joint", 1.06399, -0.04545)),
    Joint("pinky_proximal_joint", "hand_base_link", "pinky_proximal",
          (0.00028533, -0.13571, 0.025488), (3.0369, 0, 0), (0.0, 1.47)),
    Joint("pinky_intermediate_joint", "pinky_proximal", "pinky_intermediate",
          (-0.0024229, 0.032041, -0.001), limits=(-0.04545, 1.56), mimic=("pinky_proximal_joint", 1.06399, -0.04545)),
)

#: real link masses (kg); see SHARED_MASS for links split in two here
MASS: dict[str, float] = {
    "hand_base_link": 0.14143,
    "thumb_proximal_base": 0.0018869,
    "thumb_proximal": 0.0066075,
    "thumb_intermediate": 0.0037847,
    "thumb_distal": 0.0033441,
    "index_proximal": 0.0042403,
    "middle_proximal": 0.0042403,
    "ring_proximal": 0.0042403,
    "pinky_proximal": 0.0042403,
    "index_intermediate": 0.0045683,
    "middle_intermediate": 0.0050396,
    "ring_intermediate": 0.0045683,
    "pinky_intermediate": 0.0035996,
}

FINGERS = ("index", "middle", "ring", "pinky")

#: real link -> added link that carries part of its geometry, and so part of its mass
SHARED_MASS: dict[str, str] = {
    "hand_base_link": "wrist_mount",
    **{f"{f}_intermediate": f"{f}_distal" for f in FINGERS},
}

#: measured on the real meshes by fit_primitives.py (the ring finger shares the index
#: finger's phalanges). SPLIT_MM: y (mm, intermediate link frame) of the split plane,
#: SPLIT_FRACTION x the distance from the intermediate joint to the tip end. PADS: the
#: fingertip pad on each real distal link (its frame, metres): thumb_distal for the thumb,
#: <finger>_intermediate for the others
SPLIT_MM: dict[str, float] = {'index': 22.6, 'middle': 24.3, 'pinky': 18.7}
PADS: dict[str, tuple[float, float, float]] = {
    'thumb': (0.01128, 0.01444, -0.006),
    'index': (-0.00583, 0.03714, -0.005),
    'middle': (-0.00603, 0.04057, -0.005),
    'pinky': (-0.00456, 0.02942, -0.005),
}

# ----------------------------------------------------------------------------- geometry
#: fitted primitives, link frames (metres, radians). Printed by fit_primitives.py; the four
#: proximal phalanges share one shape, as do the index and ring intermediate phalanges
GEOMETRY: dict[str, tuple] = {
    'finger_proximal': (
        Box((0.0002, 0.0124, -0.0060), (-0.009, 0.009, 0.034), size=(0.0185, 0.0092, 0.0134)),
        Cylinder((0.0011, -0.0012, -0.0059), (0.000, -0.002, 0.000), radius=0.0077, length=0.0135),
        Cylinder((0.0010, 0.0270, -0.0060), (-0.005, 0.000, 0.000), radius=0.0075, length=0.0133),
    ),
    'index_intermediate': (
        Cylinder((0.0030, -0.0034, -0.0050), (-0.008, 0.007, 0.000), radius=0.0045, length=0.0069),
        Box((0.0032, 0.0102, -0.0050), (-0.007, 0.009, 0.013), size=(0.0121, 0.0194, 0.0105)),
    ),
    'index_distal': (
        Box((0.0007, 0.0073, -0.0050), (-0.002, 0.000, 0.267), size=(0.0097, 0.0171, 0.0101)),
        Cylinder((-0.0013, 0.0181, -0.0050), (0.001, -0.010, 0.000), radius=0.0040, length=0.0084),
    ),
    'middle_intermediate': (
        Cylinder((0.0034, -0.0024, -0.0050), (-0.004, 0.010, 0.000), radius=0.0050, length=0.0082),
        Box((0.0025, 0.0123, -0.0050), (0.003, 0.007, 0.090), size=(0.0131, 0.0265, 0.0108)),
    ),
    'middle_distal': (
        Box((-0.0002, 0.0092, -0.0050), (0.004, 0.016, 0.184), size=(0.0108, 0.0131, 0.0103)),
        Cylinder((-0.0015, 0.0193, -0.0050), (-0.129, -0.248, 0.016), radius=0.0043, length=0.0085),
    ),
    'pinky_intermediate': (
        Cylinder((0.0032, -0.0025, -0.0050), (-0.002, 0.001, 0.000), radius=0.0050, length=0.0081),
        Box((0.0030, 0.0096, -0.0050), (0.007, -0.002, 0.044), size=(0.0127, 0.0211, 0.0108)),
    ),
    'pinky_distal': (
        Box((0.0013, 0.0064, -0.0050), (0.005, -0.011, 0.362), size=(0.0101, 0.0100, 0.0104)),
        Cylinder((-0.0001, 0.0140, -0.0050), (-0.041, -0.014, 0.000), radius=0.0042, length=0.0088),
    ),
    'thumb_proximal_base': (
        Box((-0.0082, 0.0023, -0.0064), (0.003, 0.081, -0.259), size=(0.0096, 0.0096, 0.0154)),
        Box((0.0012, -0.0019, -0.0085), (0.004, 0.005, 0.135), size=(0.0081, 0.0123, 0.0116)),
    ),
    'thumb_proximal': (
        Box((0.0193, 0.0120, -0.0082), (-0.015, -0.004, -0.957), size=(0.0286, 0.0485, 0.0168)),
        Box((0.0385, 0.0223, -0.0073), (-0.065, 0.045, -0.870), size=(0.0256, 0.0315, 0.0151)),
    ),
    'thumb_intermediate': (
        Box((0.0033, -0.0047, -0.0072), (-0.002, -0.001, 0.696), size=(0.0275, 0.0196, 0.0154)),
        Cylinder((0.0168, 0.0053, -0.0072), (0.013, 0.000, 0.000), radius=0.0086, length=0.0141),
    ),
    'thumb_distal': (
        Box((0.0051, 0.0015, -0.0072), (-0.059, 0.168, 0.677), size=(0.0198, 0.0132, 0.0082)),
        Cylinder((0.0114, 0.0070, -0.0052), (1.332, -0.883, -0.711), radius=0.0060, length=0.0200),
    ),
    'wrist_mount': (
        Cylinder((0.0057, -0.0073, 0.0000), (1.573, 0.027, 0.027), radius=0.0273, length=0.0085),
        Box((0.0055, -0.0332, 0.0009), (-0.034, -0.041, -0.106), size=(0.0357, 0.0452, 0.0496)),
    ),
    'hand_base_link': (
        Box((0.0077, -0.0885, 0.0013), (-0.024, -0.017, -0.012), size=(0.0278, 0.0742, 0.0754)),
        Box((0.0096, -0.1321, 0.0021), (-0.023, 0.013, 0.377), size=(0.0215, 0.0070, 0.0670)),
        Box((-0.0128, -0.0897, 0.0084), (0.166, 0.025, 0.193), size=(0.0074, 0.0738, 0.0544)),
    ),
}

#: links whose shape is another link's entry in GEOMETRY
SHAPE_OF: dict[str, str] = {
    **{f"{f}_proximal": "finger_proximal" for f in FINGERS},
    "ring_intermediate": "index_intermediate",
    "ring_distal": "index_distal",
}


def _split(finger: str) -> float:
    """y (m) of the split plane of a finger's intermediate phalanx."""
    return SPLIT_MM["index" if finger == "ring" else finger] / 1000


def _pad(finger: str) -> tuple[float, float, float]:
    """Pad point in the link that carries the finger's tip (metres)."""
    if finger == "thumb":
        return PADS["thumb"]
    x, y, z = PADS["index" if finger == "ring" else finger]
    return (x, y - _split(finger), z)


def joints() -> tuple[Joint, ...]:
    """The real joints plus the fixed wrist, distal-split and fingertip joints."""
    added = [Joint("wrist_mount_joint", "hand_base_link", "wrist_mount", (0.0, 0.0, 0.0))]
    added += [Joint(f"{f}_distal_split_joint", f"{f}_intermediate", f"{f}_distal", (0.0, _split(f), 0.0)) for f in FINGERS]
    added.append(Joint("thumb_tip_joint", "thumb_distal", "thumb_tip", _pad("thumb")))
    added += [Joint(f"{f}_tip_joint", f"{f}_distal", f"{f}_tip", _pad(f)) for f in FINGERS]
    return REAL_JOINTS + tuple(added)


def link_shapes(link: str) -> tuple:
    return GEOMETRY.get(SHAPE_OF.get(link, link), ())


def link_masses() -> dict[str, float]:
    """Masses of every link with geometry: the real ones, those of SHARED_MASS split
    between the real link and its added link in proportion to the primitives' volume."""
    out = dict(MASS)
    for real, added in SHARED_MASS.items():
        v_real = sum(_volume(p) for p in link_shapes(real))
        v_added = sum(_volume(p) for p in link_shapes(added))
        total = out[real]
        out[real] = total * v_real / (v_real + v_added)
        out[added] = total * v_added / (v_real + v_added)
    return out


# ----------------------------------------------------------------------------- inertia


def _volume(p) -> float:
    if isinstance(p, Box):
        return float(np.prod(p.size))
    if isinstance(p, Cylinder):
        return math.pi * p.radius**2 * p.length
    return 4 / 3 * math.pi * p.radius**3


def _unit_inertia(p) -> np.ndarray:
    """Inertia per unit mass about the primitive's centre, primitive frame."""
    if isinstance(p, Box):
        a, b, c = p.size
        return np.diag([b * b + c * c, a * a + c * c, a * a + b * b]) / 12
    if isinstance(p, Cylinder):
        r, h = p.radius, p.length
        side = (3 * r * r + h * h) / 12
        return np.diag([side, side, r * r / 2])
    return np.eye(3) * 0.4 * p.radius**2


def inertial(shapes, mass: float) -> tuple[np.ndarray, np.ndarray]:
    """Centre of mass (3,) and inertia (3, 3) about it, uniform density over the
    primitives (overlaps counted twice: a small, deliberate simplification)."""
    vols = np.array([_volume(p) for p in shapes])
    masses = mass * vols / vols.sum()
    centres = np.array([p.xyz for p in shapes], dtype=float)
    com = (masses[:, None] * centres).sum(0) / mass
    inertia = np.zeros((3, 3))
    for p, m, c in zip(shapes, masses, centres):
        R = rpy_matrix(p.rpy)
        d = c - com
        inertia += m * (R @ _unit_inertia(p) @ R.T) + m * (d @ d * np.eye(3) - np.outer(d, d))
    return com, inertia


# ----------------------------------------------------------------------------- writing
def _f(v: float) -> str:
    if abs(v) < 1e-15:  # round-off of zero: keep the file independent of the numpy/BLAS version
        return "0"
    s = f"{v:.6g}"
    return "0" if s == "-0" else s


def _v(values) -> str:
    return " ".join(_f(float(v)) for v in values)


def _geometry_xml(p) -> str:
    if isinstance(p, Box):
        return f'<box size="{_v(p.size)}"/>'
    if isinstance(p, Cylinder):
        return f'<cylinder radius="{_f(p.radius)}" length="{_f(p.length)}"/>'
    return f'<sphere radius="{_f(p.radius)}"/>'


def _link_xml(name: str, masses: dict[str, float]) -> list[str]:
    shapes = link_shapes(name)
    if not shapes:
        return [f"  <link name={quoteattr(name)}/>"]
    lines = [f"  <link name={quoteattr(name)}>"]
    com, I = inertial(shapes, masses[name])
    lines += [
        "    <inertial>",
        f'      <origin xyz="{_v(com)}" rpy="0 0 0"/>',
        f'      <mass value="{_f(masses[name])}"/>',
        f'      <inertia ixx="{_f(I[0, 0])}" ixy="{_f(I[0, 1])}" ixz="{_f(I[0, 2])}" '
        f'iyy="{_f(I[1, 1])}" iyz="{_f(I[1, 2])}" izz="{_f(I[2, 2])}"/>',
        "    </inertial>",
    ]
    for tag in ("visual", "collision"):
        for p in shapes:
            lines.append(f"    <{tag}>")
            lines.append(f'      <origin xyz="{_v(p.xyz)}" rpy="{_v(p.rpy)}"/>')
            lines.append(f"      <geometry>{_geometry_xml(p)}</geometry>")
            if tag == "visual":
                lines.append('      <material name="inspire_grey"/>')
            lines.append(f"    </{tag}>")
    lines.append("  </link>")
    return lines


def _joint_xml(j: Joint) -> list[str]:
    lines = [
        f"  <joint name={quoteattr(j.name)} type=\"{j.type}\">",
        f'    <origin xyz="{_v(j.xyz)}" rpy="{_v(j.rpy)}"/>',
        f"    <parent link={quoteattr(j.parent)}/>",
        f"    <child link={quoteattr(j.child)}/>",
    ]
    if j.limits is not None:
        lines.append(f'    <axis xyz="{_v(j.axis)}"/>')
        lines.append(f'    <limit lower="{_f(j.limits[0])}" upper="{_f(j.limits[1])}" effort="1" velocity="0.5"/>')
    if j.mimic is not None:
        src, mult, off = j.mimic
        lines.append(f'    <mimic joint={quoteattr(src)} multiplier="{_f(mult)}" offset="{_f(off)}"/>')
    lines.append("  </joint>")
    return lines


def urdf_text() -> str:
    """The whole URDF as a string (deterministic)."""
    js = joints()
    links = ["base"] + [j.child for j in js]
    masses = link_masses()
    out = [
        '<?xml version="1.0"?>',
        "<!-- Generated by build_urdf.py (cmt Inspire plugin): edit the tables there, not this file. -->",
        '<robot name="inspire_right">',
        '  <material name="inspire_grey"><color rgba="0.55 0.57 0.6 1"/></material>',
    ]
    for name in links:
        out += _link_xml(name, masses)
    for j in js:
        out += _joint_xml(j)
    out.append("</robot>")
    return "\n".join(out) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="Write the Inspire plugin's URDF from the tables in this file.")
    ap.add_argument("--check", action="store_true", help="do not write; exit 1 if the URDF is out of date")
    ap.add_argument("--output", type=Path, default=OUTPUT)
    args = ap.parse_args(argv)
    text = urdf_text()
    if args.check:
        current = args.output.read_text() if args.output.exists() else ""
        if current != text:
            print(f"{args.output} is out of date: run python tools/inspire/{Path(__file__).name}", file=sys.stderr)
            return 1
        return 0
    args.output.write_text(text)
    print(f"wrote {args.output}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
