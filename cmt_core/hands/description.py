"""Hand description files: the small TOML file that turns a URDF into a cmt hand.

Format (all lengths in metres, angles in radians; paths relative to the file)::

    name = "myhand"
    urdf = "myhand.urdf"
    surface_points = 1024            # P, optional

    [links]                          # link -> canonical part (name or id, see cmt_core.parts)
    palm = "palm"
    index_link1 = "index_proximal"   # links not listed collide but carry no surface points

    [open_pose]                      # optional; unlisted joints take 0 clamped into limits
    thumb_yaw = 0.3

    [palm]                           # root frame, open pose
    centre = [0.0, -0.02, 0.08]
    normal = [0.0, -1.0, 0.0]        # out of the palm, towards a held object
    finger = [0.0, 0.0, 1.0]         # wrist → fingertips

    [[keypoints]]
    name = "index_tip"
    link = "index_link2"
    xyz = [0.0, 0.0, 0.03]
    fingertip = true

    [mimic]                          # optional, in addition to the URDF's <mimic> tags
    joint_b = { source = "joint_a", multiplier = 1.0, offset = 0.0 }

    [fitted]                         # optional record: URDF primitives fitted to meshes
    "link_3.0" = { kind = "box+capsule", pieces = 2, mesh = "meshes/link_3.0.stl", worst_mm = 1.2, mean_mm = 0.4 }

Link names with dots or other punctuation must be quoted keys (``"link_3.0" = "index_distal"``).
A mapped link whose URDF collision includes meshes gets primitives fitted to them when
the hand loads (:mod:`cmt_core.hands.fit`; ``URDFHand.approximated`` says how close).
A mesh collision named ``cmt_convex...`` (``<collision name="cmt_convex_0">``) is a convex
piece instead, kept as it is: cmt's model collides with its convex hull, as simulators do
(``cmt hands new`` writes them for a link that primitives do not follow closely).

Every problem raises :class:`~cmt_core.errors.DescriptionError` naming the file and the fix.
"""

from __future__ import annotations

import math
import tomllib
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import DescriptionError
from ..parts import part_id
from .articulated import Keypoint
from .model import PalmFrame
from .primitives import CONVEX_COLLISION, Primitive, convex_piece, read_convex_vertices
from .urdf_tools import rpy_matrix


@dataclass(frozen=True)
class MimicRule:
    """``value(joint) = multiplier * value(source) + offset``."""

    joint: str
    source: str
    multiplier: float = 1.0
    offset: float = 0.0


@dataclass(frozen=True)
class UrdfJoint:
    name: str
    type: str
    parent: str
    child: str
    lower: float
    upper: float
    origin: tuple[tuple[float, ...], ...] = ((1, 0, 0, 0), (0, 1, 0, 0), (0, 0, 1, 0), (0, 0, 0, 1))
    axis: tuple[float, float, float] = (1.0, 0.0, 0.0)


@dataclass(frozen=True)
class MeshCollision:
    """A ``<collision>`` whose geometry is a mesh (cmt fits primitives to it, :mod:`.fit`)."""

    link: str
    filename: str  #: as written in the URDF
    path: Path | None  #: the file it resolves to, None when not found
    scale: tuple[float, float, float] = (1.0, 1.0, 1.0)
    origin: tuple[tuple[float, ...], ...] = ((1, 0, 0, 0), (0, 1, 0, 0), (0, 0, 1, 0), (0, 0, 0, 1))


@dataclass(frozen=True)
class UrdfFacts:
    """What cmt reads from a URDF itself (the kinematics go through pytorch-kinematics)."""

    root_link: str
    links: tuple[str, ...]
    joints: tuple[UrdfJoint, ...]
    primitives: tuple[Primitive, ...]
    mimic: tuple[MimicRule, ...]
    meshes: tuple[MeshCollision, ...] = ()

    def mesh_links(self) -> list[str]:
        """Links with at least one mesh collision, in URDF link order."""
        with_mesh = {m.link for m in self.meshes}
        return [l for l in self.links if l in with_mesh]

    def mesh_only_links(self) -> list[str]:
        """Links whose collision geometry is only meshes (no primitive)."""
        with_prims = {p.link for p in self.primitives}
        return sorted({m.link for m in self.meshes if m.link not in with_prims})


def _no_dotted_keys(path: Path, table: str, values: dict, leaf_tables: bool = False) -> None:
    """Raise when a bare dotted key (``link_3.0 = ...``) split a name into nested tables.

    leaf_tables: the table's values are inline tables themselves (``[mimic]``, ``[fitted]``).
    """
    for key, value in values.items():
        nested = isinstance(value, dict) and (not leaf_tables or all(isinstance(v, dict) for v in value.values()))
        if nested:
            inner, leaf = next(iter(value.items()), ("0", "..."))
            leaf = f'"{leaf}"' if isinstance(leaf, str) else "{ ... }" if isinstance(leaf, dict) else leaf
            raise DescriptionError(
                f"{path}: [{table}] {key}.{inner} was read as a nested table: a name with a dot must be a "
                f'quoted key, e.g. "{key}.{inner}" = {leaf}'
            )


def resolve_mesh_path(urdf: Path, filename: str) -> Path | None:
    """The file a URDF mesh reference points to: relative to the URDF, absolute, or
    ``package://PKG/rest`` looked up beside the URDF and in its parent folders."""
    if filename.startswith("file://"):
        filename = filename[len("file://"):]
    if filename.startswith("package://"):
        rest = filename[len("package://"):]
        tail = rest.split("/", 1)[1] if "/" in rest else rest
        for base in (urdf.parent, *urdf.parent.parents):
            for cand in (base / tail, base / rest):
                if cand.is_file():
                    return cand.resolve()
        return None
    cand = Path(filename) if Path(filename).is_absolute() else urdf.parent / filename
    return cand.resolve() if cand.is_file() else None


@dataclass(frozen=True)
class HandDescription:
    """A parsed, validated description file."""

    path: Path
    name: str
    urdf: Path
    link_parts: dict[str, int]
    keypoints: tuple[Keypoint, ...]
    palm: PalmFrame
    open_pose: dict[str, float] = field(default_factory=dict)
    mimic: tuple[MimicRule, ...] = ()
    surface_points: int = 1024
    #: links whose URDF collision primitives were fitted to meshes (``[fitted]``, written by
    #: ``cmt hands new``): ``{link: {"mesh": ..., "worst_mm": ..., "mean_mm": ...}}``
    fitted: dict[str, dict] = field(default_factory=dict)

    @classmethod
    def from_file(cls, path: str | Path) -> "HandDescription":
        path = Path(path)
        if not path.is_file():
            raise DescriptionError(f"hand description {path} does not exist")
        try:
            raw = tomllib.loads(path.read_text())
        except tomllib.TOMLDecodeError as exc:
            raise DescriptionError(f"{path}: not valid TOML ({exc})") from exc
        return cls.from_dict(raw, path)

    @classmethod
    def from_dict(cls, raw: dict, path: Path) -> "HandDescription":
        def need(key):
            if key not in raw:
                raise DescriptionError(f"{path}: missing required key {key!r}")
            return raw[key]

        name = str(need("name"))
        urdf = (path.parent / str(need("urdf"))).resolve()
        if not urdf.is_file():
            raise DescriptionError(f"{path}: URDF {urdf} does not exist; fix the 'urdf' path (relative to the description file)")
        _no_dotted_keys(path, "links", dict(need("links")))
        _no_dotted_keys(path, "open_pose", dict(raw.get("open_pose", {})))
        _no_dotted_keys(path, "mimic", dict(raw.get("mimic", {})), leaf_tables=True)
        _no_dotted_keys(path, "fitted", dict(raw.get("fitted", {})), leaf_tables=True)
        link_parts = {}
        for link, part in dict(need("links")).items():
            try:
                link_parts[link] = part_id(part)
            except ValueError as exc:
                raise DescriptionError(f"{path}: [links] {link} = {part!r}: {exc}") from exc
        keypoints = []
        for i, kp in enumerate(raw.get("keypoints", [])):
            try:
                keypoints.append(Keypoint(str(kp["name"]), str(kp["link"]), tuple(float(v) for v in kp["xyz"]), bool(kp.get("fingertip", False))))
            except (KeyError, TypeError, ValueError) as exc:
                raise DescriptionError(f"{path}: keypoint #{i} needs name, link and xyz ({exc})") from exc
        if not keypoints:
            raise DescriptionError(f"{path}: at least one [[keypoints]] entry is required")
        palm_raw = raw.get("palm")
        if palm_raw is None:
            raise DescriptionError(f"{path}: a [palm] table with centre, normal and finger is required")
        try:
            normal = np.asarray(palm_raw["normal"], float)
            finger = np.asarray(palm_raw["finger"], float)
            centre = np.asarray(palm_raw["centre"], float)
        except KeyError as exc:
            raise DescriptionError(f"{path}: [palm] lacks {exc}") from exc
        normal = normal / np.linalg.norm(normal)
        finger = finger - normal * (finger @ normal)
        if np.linalg.norm(finger) < 1e-6:
            raise DescriptionError(f"{path}: [palm] finger must not be parallel to normal")
        finger = finger / np.linalg.norm(finger)
        palm = PalmFrame(tuple(centre.tolist()), tuple(normal.tolist()), tuple(finger.tolist()))
        mimic = tuple(
            MimicRule(j, str(r["source"]), float(r.get("multiplier", 1.0)), float(r.get("offset", 0.0)))
            for j, r in dict(raw.get("mimic", {})).items()
        )
        desc = cls(
            path=path,
            name=name,
            urdf=urdf,
            link_parts=link_parts,
            keypoints=tuple(keypoints),
            palm=palm,
            open_pose={k: float(v) for k, v in dict(raw.get("open_pose", {})).items()},
            mimic=mimic,
            surface_points=int(raw.get("surface_points", 1024)),
            fitted={str(k): dict(v) for k, v in dict(raw.get("fitted", {})).items()},
        )
        desc.validate_against(parse_urdf(urdf))
        return desc

    def validate_against(self, facts: UrdfFacts) -> None:
        links = set(facts.links)
        joints = {j.name for j in facts.joints}
        for link in self.link_parts:
            if link not in links:
                raise DescriptionError(
                    f"{self.path}: [links] names unknown link {link!r}; the URDF {self.urdf.name} has links {sorted(links)}"
                )
        for kp in self.keypoints:
            if kp.link not in links:
                raise DescriptionError(f"{self.path}: keypoint {kp.name!r} is on unknown link {kp.link!r}")
            if kp.fingertip and kp.link not in self.link_parts:
                raise DescriptionError(
                    f"{self.path}: fingertip keypoint {kp.name!r} is on link {kp.link!r}, which has no canonical "
                    "part; map that link in [links] (usually to a distal part)"
                )
        for j in self.open_pose:
            if j not in joints:
                raise DescriptionError(f"{self.path}: [open_pose] names unknown joint {j!r}")
        for rule in self.mimic:
            if rule.joint not in joints or rule.source not in joints:
                raise DescriptionError(f"{self.path}: [mimic] {rule.joint} <- {rule.source}: unknown joint")


# ---------------------------------------------------------------------- URDF facts
def _origin(elem) -> np.ndarray:
    out = np.eye(4)
    if elem is None:
        return out
    out[:3, :3] = rpy_matrix(float(v) for v in elem.get("rpy", "0 0 0").split())
    out[:3, 3] = [float(v) for v in elem.get("xyz", "0 0 0").split()]
    return out


def _convex_collision(urdf: Path, link: str, filename: str, found: Path | None, scale, origin) -> Primitive:
    """The ``convex`` primitive of a ``<collision name="cmt_convex...">`` mesh."""
    if found is None:
        raise DescriptionError(f"URDF {urdf}: link {link!r}: convex piece {filename!r} not found; put the mesh "
                               "file where the URDF names it (relative to the URDF)")
    try:
        return convex_piece(link, read_convex_vertices(found, scale), origin)
    except ValueError:
        raise DescriptionError(f"URDF {urdf}: link {link!r}: convex piece {filename!r} is flat or empty (a convex "
                               "piece needs at least 4 vertices not in one plane); write it as a closed convex mesh "
                               "or drop the cmt_convex name to have cmt fit primitives to it") from None


def parse_urdf(path: str | Path) -> UrdfFacts:
    """Links, joints, collision primitives and mimic tags of a URDF.

    Collision ``<mesh>`` elements are listed in :attr:`UrdfFacts.meshes`, not loaded: cmt's
    hands use primitives (box, cylinder, sphere, and SAPIEN's ``<capsule radius length>``),
    fitted to a mapped link's meshes when the hand loads (:mod:`cmt_core.hands.fit`). A mesh
    collision named ``cmt_convex...`` is a convex piece: its file's vertices are read and it is
    a ``convex`` primitive (their hull), as simulators collide with it.
    """
    path = Path(path)
    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError) as exc:
        raise DescriptionError(f"cannot parse URDF {path}: {exc}") from exc
    links = tuple(l.get("name") for l in root.findall("link"))
    joints, mimic = [], []
    children = set()
    for j in root.findall("joint"):
        lim = j.find("limit")
        lower = float(lim.get("lower", 0)) if lim is not None else 0.0
        upper = float(lim.get("upper", 0)) if lim is not None else 0.0
        parent, child = j.find("parent").get("link"), j.find("child").get("link")
        children.add(child)
        ax = j.find("axis")
        axis = tuple(float(v) for v in ax.get("xyz").split()) if ax is not None else (1.0, 0.0, 0.0)
        norm = math.sqrt(sum(a * a for a in axis)) or 1.0
        origin = tuple(tuple(row) for row in _origin(j.find("origin")).tolist())
        joints.append(
            UrdfJoint(j.get("name"), j.get("type"), parent, child, lower, upper, origin, tuple(a / norm for a in axis))
        )
        m = j.find("mimic")
        if m is not None:
            mimic.append(MimicRule(j.get("name"), m.get("joint"), float(m.get("multiplier", 1)), float(m.get("offset", 0))))
    roots = [l for l in links if l not in children]
    if len(roots) != 1:
        raise DescriptionError(f"URDF {path}: expected one root link, found {roots}")
    prims, meshes = [], []
    for l in root.findall("link"):
        for c in l.findall("collision"):
            geom = c.find("geometry")
            if geom is None or len(geom) == 0:
                continue
            g = geom[0]
            o = _origin(c.find("origin"))
            origin = tuple(tuple(row) for row in o.tolist())
            if g.tag == "box":
                dims = tuple(float(v) for v in g.get("size").split())
                prims.append(Primitive(l.get("name"), "box", dims, origin))
            elif g.tag == "sphere":
                prims.append(Primitive(l.get("name"), "sphere", (float(g.get("radius")), 0.0, 0.0), origin))
            elif g.tag in ("cylinder", "capsule"):
                prims.append(
                    Primitive(l.get("name"), g.tag, (float(g.get("radius")), float(g.get("length")), 0.0), origin)
                )
            elif g.tag == "mesh":
                scale = tuple(float(v) for v in g.get("scale", "1 1 1").split())
                scale = scale * 3 if len(scale) == 1 else scale
                fn = g.get("filename", "")
                found = resolve_mesh_path(path, fn)
                if (c.get("name") or "").startswith(CONVEX_COLLISION):
                    prims.append(_convex_collision(path, l.get("name"), fn, found, scale, origin))
                else:
                    meshes.append(MeshCollision(l.get("name"), fn, found, scale, origin))
    return UrdfFacts(roots[0], links, tuple(joints), tuple(prims), tuple(mimic), tuple(meshes))
