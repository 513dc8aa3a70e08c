"""A small reader of MuJoCo MJCF hand models, and their forward kinematics (numpy).

Enough of MJCF to place every body of a hand: the body tree under ``<worldbody>``, each
body's ``pos`` and orientation (``quat`` w x y z, ``euler`` with the compiler's ``eulerseq``
and ``angle``, ``axisangle``, ``xyaxes``, ``zaxis``), its hinge and slide joints (``pos``,
``axis``, ``range``), and the points that ride on it (sites, geom centres, the inertial
centre). Default classes are resolved as MuJoCo does: an element takes the attributes of
its ``class`` (or of the nearest ``childclass`` above it, else ``main``), and a class those
of the classes it is nested in. ``<include>``, ``<frame>``, free joints, ball joints and
tendons are not read (hand models of DexGraspNet and DexGraspBench use none of them for
their kinematics; a ball joint is refused).

:class:`MjcfModel` then gives the world transform of every body for joint values given by
name (missing joints at 0), in the model's own world frame.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import CmtError


class MjcfError(CmtError):
    """An MJCF file this reader cannot place the bodies of."""


@dataclass
class MjcfJoint:
    name: str
    type: str  #: "hinge" or "slide"
    pos: np.ndarray  #: (3,) in the body frame
    axis: np.ndarray  #: (3,) unit, in the body frame
    range: tuple[float, float] | None


@dataclass
class MjcfBody:
    name: str
    parent: int  #: index of the parent body, -1 for a child of the world
    local: np.ndarray  #: (4, 4) body frame in the parent's frame at zero joints
    joints: list[MjcfJoint] = field(default_factory=list)
    points: dict[str, np.ndarray] = field(default_factory=dict)  #: named points on the body (body frame)


def _floats(text: str | None, n: int | None = None) -> np.ndarray | None:
    if text is None:
        return None
    v = np.array([float(x) for x in text.split()], dtype=np.float64)
    if n is not None and v.size != n:
        raise MjcfError(f"expected {n} numbers, got {text!r}")
    return v


def quat_matrix(q) -> np.ndarray:
    """(3, 3) rotation of a (w, x, y, z) quaternion (normalised first)."""
    w, x, y, z = np.asarray(q, dtype=np.float64) / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def axis_angle_matrix(axis, angle: float) -> np.ndarray:
    a = np.asarray(axis, dtype=np.float64)
    a = a / np.linalg.norm(a)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K


class MjcfModel:
    """The body tree of an MJCF file (module docstring)."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        try:
            root = ET.parse(self.path).getroot()
        except (ET.ParseError, OSError) as exc:
            raise MjcfError(f"cannot read MJCF {self.path}: {exc}") from None
        compiler = root.find("compiler")
        self._degrees = compiler is None or compiler.get("angle", "degree") == "degree"
        self._eulerseq = "xyz" if compiler is None else compiler.get("eulerseq", "xyz")
        self._defaults: dict[str, dict[str, dict[str, str]]] = {}
        self._parents: dict[str, str | None] = {}
        for d in root.findall("default"):
            self._read_default(d, None)
        world = root.find("worldbody")
        if world is None:
            raise MjcfError(f"{self.path} has no <worldbody>")
        self.bodies: list[MjcfBody] = []
        for b in world.findall("body"):
            self._read_body(b, -1, "main")
        if not self.bodies:
            raise MjcfError(f"{self.path} has no bodies")
        self.joints = [j for b in self.bodies for j in b.joints]
        self.joint_names = [j.name for j in self.joints]  #: in tree (MJCF) order

    # ------------------------------------------------------------------ reading
    def _read_default(self, elem, parent: str | None) -> None:
        name = elem.get("class", "main")
        self._parents[name] = parent
        self._defaults[name] = {child.tag: dict(child.attrib) for child in elem if child.tag != "default"}
        for child in elem.findall("default"):
            self._read_default(child, name)

    def _attrs(self, elem, cls: str) -> dict[str, str]:
        """The element's attributes over those of its class chain."""
        cls = elem.get("class", cls)
        chain = []
        c: str | None = cls
        while c is not None:
            if c not in self._parents:
                if c == "main":
                    break
                raise MjcfError(f"{self.path}: unknown default class {c!r}")
            chain.append(c)
            c = self._parents[c]
        out: dict[str, str] = {}
        for c in reversed(chain):
            out.update(self._defaults.get(c, {}).get(elem.tag, {}))
        out.update(elem.attrib)
        return out

    def _angle(self, v: float) -> float:
        return math.radians(v) if self._degrees else v

    def _rotation(self, a: dict[str, str]) -> np.ndarray:
        if "quat" in a:
            return quat_matrix(_floats(a["quat"], 4))
        if "axisangle" in a:
            v = _floats(a["axisangle"], 4)
            return axis_angle_matrix(v[:3], self._angle(v[3]))
        if "euler" in a:
            e = _floats(a["euler"], 3)
            R = np.eye(3)
            for ax, ang in zip(self._eulerseq, e):
                unit = np.eye(3)["xyzXYZ".index(ax) % 3]
                step = axis_angle_matrix(unit, self._angle(ang))
                R = R @ step if ax.islower() else step @ R  # lower case: moving axes
            return R
        if "xyaxes" in a:
            v = _floats(a["xyaxes"], 6)
            x = v[:3] / np.linalg.norm(v[:3])
            y = v[3:] - x * (x @ v[3:])
            y /= np.linalg.norm(y)
            return np.stack([x, y, np.cross(x, y)], axis=1)
        if "zaxis" in a:
            z = _floats(a["zaxis"], 3)
            z = z / np.linalg.norm(z)
            from ..sim.protocols import rotation_taking

            return rotation_taking(np.array([0.0, 0.0, 1.0]), z)
        return np.eye(3)

    def _read_body(self, elem, parent: int, cls: str) -> None:
        a = dict(elem.attrib)
        local = np.eye(4)
        local[:3, :3] = self._rotation(a)
        pos = _floats(a.get("pos"), 3)
        if pos is not None:
            local[:3, 3] = pos
        name = a.get("name", f"body{len(self.bodies)}")
        body = MjcfBody(name, parent, local)
        index = len(self.bodies)
        self.bodies.append(body)
        child_cls = a.get("childclass", cls)
        for j in elem.findall("joint"):
            ja = self._attrs(j, child_cls)
            kind = ja.get("type", "hinge")
            if kind == "free":
                continue
            if kind not in ("hinge", "slide"):
                raise MjcfError(f"{self.path}: joint {ja.get('name')!r} of type {kind!r} is not supported")
            axis = _floats(ja.get("axis", "0 0 1"), 3)
            rng = _floats(ja.get("range"), 2)
            limited = ja.get("limited", "auto")
            if rng is not None and kind == "hinge":
                rng = np.array([self._angle(v) for v in rng])
            body.joints.append(MjcfJoint(
                name=ja.get("name", f"{name}_joint{len(body.joints)}"),
                type=kind,
                pos=_floats(ja.get("pos", "0 0 0"), 3),
                axis=axis / np.linalg.norm(axis),
                range=None if rng is None or limited == "false" else (float(rng[0]), float(rng[1])),
            ))
        for k, s in enumerate(elem.findall("site")):
            sa = self._attrs(s, child_cls)
            body.points[f"site:{sa.get('name', k)}"] = _floats(sa.get("pos", "0 0 0"), 3)
        for k, g in enumerate(elem.findall("geom")):
            ga = self._attrs(g, child_cls)
            if "pos" in ga:
                body.points[f"geom:{ga.get('name', k)}"] = _floats(ga["pos"], 3)
        inertial = elem.find("inertial")
        if inertial is not None and inertial.get("pos"):
            body.points["inertial"] = _floats(inertial.get("pos"), 3)
        for child in elem.findall("body"):
            self._read_body(child, index, child_cls)

    # ------------------------------------------------------------------ kinematics
    def body_index(self, name: str) -> int:
        for i, b in enumerate(self.bodies):
            if b.name == name:
                return i
        raise KeyError(name)

    def forward(self, joints: dict[str, float] | None = None, root: np.ndarray | None = None) -> np.ndarray:
        """(N, 4, 4) world transform of every body (in :attr:`bodies` order) for joint values
        by name (radians, metres; missing joints read 0), the world placed at ``root``."""
        joints = joints or {}
        out = np.zeros((len(self.bodies), 4, 4))
        base = np.eye(4) if root is None else np.asarray(root, dtype=np.float64)
        for i, b in enumerate(self.bodies):
            T = (base if b.parent < 0 else out[b.parent]) @ b.local
            for j in b.joints:
                q = float(joints.get(j.name, 0.0))
                M = np.eye(4)
                if j.type == "hinge":
                    R = axis_angle_matrix(j.axis, q)
                    M[:3, :3] = R
                    M[:3, 3] = j.pos - R @ j.pos  # rotation about the joint's anchor
                else:
                    M[:3, 3] = q * j.axis
                T = T @ M
            out[i] = T
        return out

    def joint_frames(self, joints: dict[str, float] | None = None) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Every joint's (anchor, unit axis) in the world frame at the given joint values."""
        frames = self.forward(joints)
        res = {}
        for i, b in enumerate(self.bodies):
            for j in b.joints:
                T = frames[i]
                res[j.name] = (T[:3, :3] @ j.pos + T[:3, 3], T[:3, :3] @ j.axis)
        return res
