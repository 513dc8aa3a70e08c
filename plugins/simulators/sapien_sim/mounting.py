"""The hand's URDF, mounted on a virtual 6-DoF arm for SAPIEN.

A teleported root does not carry the object (a kinematic jump has no contact velocity), so
the hand's root is moved by joints: the generated URDF puts a fixed base link
``cmt_mount_base`` in front of the hand's root link, then 3 prismatic joints (x, y, z of the
base frame) and 3 revolute joints (about x, y, z), all PD-driven. The base is placed at the
grasp's initial root pose, so every virtual joint starts at 0 and the virtual revolute joints
never approach gimbal lock.

The mounted URDF also

- drops ``<visual>`` elements (no render system; :func:`cmt_core.hands.urdf_tools.collision_only_urdf`);
- drops ``<mimic>`` tags: SAPIEN would couple mimic joints with tendons; cmt drives every
  joint, mimic ones included, to the value the hand model's full joint dict gives it;
- gives a tiny inertia to links that have neither inertia nor collision geometry (frames),
  which PhysX cannot simulate at zero mass.

Collision meshes stay: SAPIEN gives each mesh file one convex shape, its convex hull. A link's
convex pieces (``<collision name="cmt_convex_N">``, one file each, see
:mod:`cmt_core.hands.primitives`) therefore collide in PhysX exactly as in cmt's model.
:func:`convex_shape_count` counts them, to check a mounted hand against its model.
"""

from __future__ import annotations

import hashlib
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

from cmt_core.io import atomic_write_bytes

PREFIX = "cmt_mount_"
BASE_LINK = PREFIX + "base"
PRISMATIC = (PREFIX + "x", PREFIX + "y", PREFIX + "z")
REVOLUTE = (PREFIX + "rx", PREFIX + "ry", PREFIX + "rz")
VIRTUAL_JOINTS = PRISMATIC + REVOLUTE
_AXES = ("1 0 0", "0 1 0", "0 0 1")
VIRTUAL_MASS = 0.05  #: kg of each virtual link
FRAME_MASS = 1e-4  #: kg given to massless frame links


def _inertial(mass: float, inertia: float) -> ET.Element:
    el = ET.Element("inertial")
    ET.SubElement(el, "origin", xyz="0 0 0", rpy="0 0 0")
    ET.SubElement(el, "mass", value=f"{mass:g}")
    ET.SubElement(el, "inertia", ixx=f"{inertia:g}", iyy=f"{inertia:g}", izz=f"{inertia:g}", ixy="0", ixz="0", iyz="0")
    return el


def root_link(robot: ET.Element) -> str:
    links = [l.get("name") for l in robot.findall("link")]
    children = {j.find("child").get("link") for j in robot.findall("joint")}
    roots = [l for l in links if l not in children]
    if len(roots) != 1:
        raise ValueError(f"URDF has {len(roots)} root links ({roots}); a hand URDF needs exactly one")
    return roots[0]


def convex_shape_count(urdf_path: str | Path) -> dict[str, int]:
    """``{link: convex pieces}`` of a URDF's ``cmt_convex`` collisions (links without: absent)."""
    from cmt_core.hands.primitives import CONVEX_COLLISION

    out: dict[str, int] = {}
    for link in ET.parse(str(urdf_path)).getroot().findall("link"):
        n = sum(1 for c in link.findall("collision") if (c.get("name") or "").startswith(CONVEX_COLLISION)
                and c.find("geometry/mesh") is not None)
        if n:
            out[link.get("name")] = n
    return out


def mounted_urdf(urdf_path: str | Path, out_dir: str | Path | None = None) -> tuple[Path, str]:
    """Write (once, cached by content) the mounted URDF; returns (path, hand root link)."""
    from cmt_core.hands.urdf_tools import collision_only_urdf

    out_dir = Path(out_dir or Path(tempfile.gettempdir()) / "cmt_urdf")
    clean = collision_only_urdf(urdf_path, out_dir)
    text = clean.read_bytes()
    digest = hashlib.sha1(text + b"mount-v1").hexdigest()[:16]
    robot = ET.fromstring(text)
    root = root_link(robot)
    out = out_dir / f"{Path(urdf_path).stem}-mounted-{digest}.urdf"
    if out.exists():
        return out, root
    names = {l.get("name") for l in robot.findall("link")} | {j.get("name") for j in robot.findall("joint")}
    clash = sorted(n for n in names if n and n.startswith(PREFIX))
    if clash:
        raise ValueError(f"hand URDF uses the reserved prefix {PREFIX!r}: {clash}")
    for joint in robot.findall("joint"):
        for mimic in joint.findall("mimic"):
            joint.remove(mimic)
    for link in robot.findall("link"):
        if link.find("inertial") is None and link.find("collision") is None:
            link.append(_inertial(FRAME_MASS, 1e-9))

    chain_links = [BASE_LINK] + [PREFIX + f"l{i}" for i in range(5)] + [root]
    new = []
    for name in chain_links[:-1]:
        link = ET.Element("link", name=name)
        link.append(_inertial(VIRTUAL_MASS, 1e-5))
        new.append(link)
    for i, jname in enumerate(VIRTUAL_JOINTS):
        kind = "prismatic" if i < 3 else "revolute"
        j = ET.Element("joint", name=jname, type=kind)
        ET.SubElement(j, "parent", link=chain_links[i])
        ET.SubElement(j, "child", link=chain_links[i + 1])
        ET.SubElement(j, "origin", xyz="0 0 0", rpy="0 0 0")
        ET.SubElement(j, "axis", xyz=_AXES[i % 3])
        lim = 1.0 if kind == "prismatic" else 3.14159
        ET.SubElement(j, "limit", lower=f"{-lim}", upper=f"{lim}", effort="1000", velocity="10")
        new.append(j)
    for k, el in enumerate(new):
        robot.insert(k, el)
    atomic_write_bytes(out, ET.tostring(robot, encoding="utf-8", xml_declaration=True))  # workers may race
    return out, root
