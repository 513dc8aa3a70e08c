"""Small generated hand URDFs for the tests of ``cmt hands new`` (metres, radians).

Each writes a URDF (and the STL meshes it names) into a folder and returns its path. They are
built here, with round numbers, after the kinematic families of public hands: a hand whose
fingertips collide only by meshes, a three-finger hand whose two fingers swivel and close
against the third from across the palm, a five-finger hand with a wrist above the palm, a
palm flap and mimic-coupled phalanges with mesh collision (in one variant the flap carries the
ring and little fingers), a five-finger hand with two-link fingers whose palm is a mesh and
whose distal links mix a mesh with a sphere, and a palm mesh written as convex pieces. The
fingers point along +z, except in the variant of the three-finger hand whose fingers lie flat.
"""

from __future__ import annotations

from pathlib import Path

import pytest


def _geometry(kind: str, *dims: float) -> str:
    if kind == "box":
        return f'<box size="{dims[0]} {dims[1]} {dims[2]}"/>'
    if kind == "cylinder":
        return f'<cylinder radius="{dims[0]}" length="{dims[1]}"/>'
    if kind == "sphere":
        return f'<sphere radius="{dims[0]}"/>'
    raise ValueError(kind)


def _link(name: str, *collisions: tuple[str, str]) -> str:
    """collisions: (geometry xml, "x y z") pairs."""
    body = "".join(f'<collision><origin xyz="{xyz}"/><geometry>{g}</geometry></collision>' for g, xyz in collisions)
    return f'<link name="{name}">{body}</link>'


def _mesh(filename: str) -> str:
    return f'<mesh filename="{filename}"/>'


def _joint(name, parent, child, xyz, *, rpy="0 0 0", axis="-1 0 0", lower=0.0, upper=1.5, kind="revolute",
           mimic: tuple | None = None) -> str:
    """mimic: (source joint, multiplier) or (source joint, multiplier, offset)."""
    limit = "" if kind == "fixed" else f'<axis xyz="{axis}"/><limit lower="{lower}" upper="{upper}" effort="1" velocity="1"/>'
    tag = "" if mimic is None else (f'<mimic joint="{mimic[0]}" multiplier="{mimic[1]}" '
                                    f'offset="{mimic[2] if len(mimic) > 2 else 0}"/>')
    return (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="{xyz}" rpy="{rpy}"/>{limit}{tag}</joint>')


def _write(folder: Path, name: str, parts: list[str]) -> Path:
    urdf = folder / f"{name}.urdf"
    urdf.write_text(f'<?xml version="1.0"?><robot name="{name}">' + "".join(parts) + "</robot>")
    return urdf


def _capsule_stl(folder: Path, name: str, length: float, radius: float, z: float) -> str:
    """An STL capsule along z from z - length/2 - radius to z + length/2 + radius."""
    trimesh = pytest.importorskip("trimesh")
    (folder / "meshes").mkdir(parents=True, exist_ok=True)
    mesh = trimesh.creation.capsule(height=length, radius=radius, count=[12, 12])
    mesh.apply_translation([0.0, 0.0, z])
    mesh.export(folder / "meshes" / f"{name}.stl")
    return f"meshes/{name}.stl"


def _box_stl(folder: Path, name: str, extents, centre) -> str:
    trimesh = pytest.importorskip("trimesh")
    (folder / "meshes").mkdir(parents=True, exist_ok=True)
    mesh = trimesh.creation.box(extents=extents)
    mesh.apply_translation(centre)
    mesh.export(folder / "meshes" / f"{name}.stl")
    return f"meshes/{name}.stl"


def mesh_fingertip_hand(folder: Path) -> Path:
    """A 3-finger hand (a thumb opposing two fingers) whose distal links collide only by STL meshes."""
    folder.mkdir(parents=True, exist_ok=True)
    tip = _capsule_stl(folder, "tip", 0.02, 0.008, 0.0)
    parts = [_link("palm", (_geometry("box", 0.07, 0.02, 0.09), "0 0 0.045"))]
    for f, xyz, rpy in (("index", "0.02 0 0.09", "0 0 0"), ("middle", "-0.02 0 0.09", "0 0 0"),
                        ("thumb", "0.04 -0.01 0.03", "0 1.2 0")):
        parts.append(_link(f"{f}_proximal", (_geometry("cylinder", 0.008, 0.025), "0 0 0.0125")))
        parts.append(_link(f"{f}_distal", (_mesh(tip), "0 0 0.014")))
        parts.append(_joint(f"{f}_j1", "palm", f"{f}_proximal", xyz, rpy=rpy, axis="1 0 0"))
        parts.append(_joint(f"{f}_j2", f"{f}_proximal", f"{f}_distal", "0 0 0.033", axis="1 0 0"))
    return _write(folder, "meshhand", parts)


def opposed_three_finger_hand(folder: Path, flat: bool = False) -> Path:
    """Barrett-like: two fingers on +y that swivel about the palm normal (+z) on a base link,
    one fixed finger on -y; all flex by negative angles and close against each other above
    the palm. The palm mixes a box with a mesh (the wrist-side cylinder). ``flat``: at 0 the
    fingers lie flat, the two pointing +y and the fixed one -y (as in the BH8-282's URDF);
    their flexion axes are then all parallel to x."""
    folder.mkdir(parents=True, exist_ok=True)
    trimesh = pytest.importorskip("trimesh")
    (folder / "meshes").mkdir(parents=True, exist_ok=True)
    cyl = trimesh.creation.cylinder(radius=0.035, height=0.03, sections=24)
    cyl.apply_translation([0.0, 0.0, -0.015])
    cyl.export(folder / "meshes" / "base_cylinder.stl")
    parts = [_link("base_link", (_geometry("box", 0.08, 0.07, 0.03), "0 0 0.015"),
                   (_mesh("meshes/base_cylinder.stl"), "0 0 0"))]
    fingers = [("finger_1", "0.025 0.025 0.03", (0.0, 3.14)), ("finger_2", "-0.025 0.025 0.03", (-3.14, 0.0)),
               ("finger_3", "0 -0.025 0.03", None)]
    for f, xyz, swivel in fingers:
        if swivel is not None:
            parts.append(_link(f"{f}_prox_link", (_geometry("box", 0.02, 0.02, 0.01), "0 0 0.005")))
            parts.append(_joint(f"{f}_prox_joint", "base_link", f"{f}_prox_link", xyz, axis="0 0 1",
                                lower=swivel[0], upper=swivel[1]))
            parent, med_xyz, rpy = f"{f}_prox_link", "0 0 0.012", "-1.5708 0 0" if flat else "0 0 0"
        else:
            parent, med_xyz = "base_link", xyz.replace("0.03", "0.042")
            rpy = "-1.5708 0 3.14159" if flat else "0 0 3.14159"
        parts.append(_link(f"{f}_med_link", (_geometry("cylinder", 0.009, 0.05), "0 0 0.025")))
        parts.append(_link(f"{f}_dist_link", (_geometry("cylinder", 0.008, 0.035), "0 0 0.0175")))
        parts.append(_joint(f"{f}_med_joint", parent, f"{f}_med_link", med_xyz, rpy=rpy, lower=-2.4, upper=0.0))
        parts.append(_joint(f"{f}_dist_joint", f"{f}_med_link", f"{f}_dist_link", "0 0 0.05", lower=-0.8, upper=0.0))
    return _write(folder, "flat3" if flat else "opposed3", parts)


#: (finger, x of its base, spread axis or None for a fixed base, spread mimic source)
_FIVE = (("index", -0.025, "0 1 0", None), ("middle", -0.005, None, None),
         ("ring", 0.015, "0 -1 0", "index_spread"), ("little", 0.035, "0 -1 0", "index_spread"))


def wristed_five_finger_hand(folder: Path, fingers_on_flap: bool = False) -> Path:
    """SVH-like: a wrist link fixed above the palm; a palm flap that swings with the thumb's
    opposition (one joint, a leaf); a thumb of an opposition joint and three flexing links; four
    fingers on knuckle spheres (spread joints on all but the middle, ring and little mimic the
    index), each three phalanges with mesh-only collision, the distal one mimicking the middle.
    A right hand: palm normal +y, thumb on -x. ``fingers_on_flap``: the ring and little fingers
    hang from the flap, which then sits on the little finger's side (as on the Schunk SVH,
    whose flap ``e2`` carries them)."""
    folder.mkdir(parents=True, exist_ok=True)
    phal = {n: _capsule_stl(folder, n, length, 0.008, length / 2 + 0.008) for n, length in
            (("p45", 0.029), ("p25", 0.009), ("p20", 0.004), ("t30", 0.014))}
    parts = [
        '<link name="base_link"/>',
        _link("hand_base", (_geometry("cylinder", 0.035, 0.03), "0 0 -0.015")),
        _link("palm_e1", (_geometry("box", 0.09, 0.025, 0.1), "0 0 0.05")),
        _link("palm_e2", (_geometry("box", 0.02, 0.02, 0.04), "0 0 0.02")),
        _joint("root_joint", "base_link", "hand_base", "0 0 0", kind="fixed"),
        _joint("hand_fixed", "hand_base", "palm_e1", "0 0 0", kind="fixed"),
        _joint("thumb_opposition", "palm_e1", "thumb_z", "-0.045 0.005 0.02", axis="0 0 -1", upper=1.0),
        _joint("palm_flap", "palm_e1", "palm_e2", "0.025 -0.005 0.03" if fingers_on_flap else "-0.035 -0.005 0.03",
               axis="0 0 1", upper=1.0, mimic=("thumb_opposition", 1.0)),
        _link("thumb_z", (_geometry("box", 0.015, 0.015, 0.015), "0 0 0.0075")),
        _link("thumb_a", (_mesh(phal["p45"]), "0 0 0")),
        _link("thumb_b", (_mesh(phal["p25"]), "0 0 0")),
        _link("thumb_c", (_mesh(phal["t30"]), "0 0 0")),
        _joint("thumb_flexion", "thumb_z", "thumb_a", "0 0 0.02", rpy="0 -0.8 0", upper=1.0),
        _joint("thumb_j3", "thumb_a", "thumb_b", "0 0 0.045", upper=1.0, mimic=("thumb_flexion", 1.0)),
        _joint("thumb_j4", "thumb_b", "thumb_c", "0 0 0.025", upper=1.4, mimic=("thumb_flexion", 1.4)),
    ]
    for f, x, spread, source in _FIVE:
        parent, xyz = "palm_e1", f"{x} 0 0.1"
        if fingers_on_flap and f in ("ring", "little"):  # in the flap's frame
            parent, xyz = "palm_e2", f"{x - 0.025:.3f} 0.005 0.07"
        if spread is None:
            parts.append(_joint(f"{f}_spread", parent, f"{f}_virtual", xyz, kind="fixed"))
        else:
            mimic = None if source is None else (source, 1.0)
            parts.append(_joint(f"{f}_spread", parent, f"{f}_virtual", xyz, axis=spread, upper=0.3, mimic=mimic))
        parts += [
            _link(f"{f}_virtual", (_geometry("sphere", 0.009), "0 0 0")),
            _link(f"{f}_proximal", (_mesh(phal["p45"]), "0 0 0")),
            _link(f"{f}_middle", (_mesh(phal["p25"]), "0 0 0")),
            _link(f"{f}_distal", (_mesh(phal["p20"]), "0 0 0")),
            _joint(f"{f}_proximal_joint", f"{f}_virtual", f"{f}_proximal", "0 0 0", upper=0.8),
            _joint(f"{f}_middle_joint", f"{f}_proximal", f"{f}_middle", "0 0 0.045", upper=1.3),
            _joint(f"{f}_distal_joint", f"{f}_middle", f"{f}_distal", "0 0 0.025", upper=1.4,
                   mimic=(f"{f}_middle_joint", 1.05)),
        ]
    return _write(folder, "flapped5" if fingers_on_flap else "wristed5", parts)


def mesh_palm_five_finger_hand(folder: Path) -> Path:
    """Ability-like: root and wrist (a mesh) fixed above a palm whose collision is one mesh;
    four fingers of two links (the second mimics the first with an offset: it starts bent, and
    would pass its limit before the first reaches its own), whose distal link mixes a mesh
    with a sphere at the tip, and a fixed tip frame without geometry; a thumb pointing -x
    that rolls about its own axis, then flexes towards the palm normal (+y)."""
    folder.mkdir(parents=True, exist_ok=True)
    wrist = _capsule_stl(folder, "wrist", 0.01, 0.03, -0.04)
    palm = _box_stl(folder, "palm", (0.085, 0.03, 0.09), (0.0, 0.0, 0.045))
    distal = _capsule_stl(folder, "distal", 0.02, 0.0075, 0.01)
    parts = [
        '<link name="base_link"/>',
        _link("base", (_mesh(wrist), "0 0 0")),
        _link("palm_base", (_mesh(palm), "0 0 0")),
        _joint("base_joint", "base_link", "base", "0 0 0", kind="fixed"),
        _joint("wrist2palm", "base", "palm_base", "0 0 0", kind="fixed"),
    ]
    for f, x in (("index", -0.03), ("middle", -0.01), ("ring", 0.01), ("pinky", 0.03)):
        parts += [
            _link(f"{f}_L1", (_geometry("box", 0.016, 0.016, 0.036), "0 0 0.02"), (_geometry("sphere", 0.0085), "0 0 0.036")),
            _link(f"{f}_L2", (_mesh(distal), "0 0 0"), (_geometry("sphere", 0.007), "0 0.001 0.028")),
            f'<link name="{f}_tip"/>',
            _joint(f"{f}_q1", "palm_base", f"{f}_L1", f"{x} 0 0.092", upper=2.0),
            _joint(f"{f}_q2", f"{f}_L1", f"{f}_L2", "0 0 0.04", upper=2.6, mimic=(f"{f}_q1", 1.05, 0.7)),
            _joint(f"{f}_tip_joint", f"{f}_L2", f"{f}_tip", "0 0 0.035", kind="fixed"),
        ]
    parts += [
        _link("thumb_L1", (_geometry("box", 0.018, 0.018, 0.03), "0 0 0.015")),
        _link("thumb_L2", (_mesh(distal), "0 0 0"), (_geometry("sphere", 0.007), "0 0.001 0.028")),
        _joint("thumb_q1", "palm_base", "thumb_L1", "-0.045 0 0.03", rpy="0 -1.5708 0", axis="0 0 1", lower=-1.5,
               upper=0.0),
        _joint("thumb_q2", "thumb_L1", "thumb_L2", "0 0 0.032", axis="-1 0 0", upper=1.5),
    ]
    return _write(folder, "meshpalm5", parts)


def pieced_palm_mesh(folder: Path) -> Path:
    """An STL palm written as convex pieces, as convex decompositions are: a slab with four
    knuckle blocks along its top edge and a thumb block on its side, overlapping it."""
    trimesh = pytest.importorskip("trimesh")
    (folder / "meshes").mkdir(parents=True, exist_ok=True)
    pieces = [trimesh.creation.box(extents=(0.08, 0.03, 0.08))]
    for x in (-0.03, -0.01, 0.01, 0.03):
        block = trimesh.creation.box(extents=(0.018, 0.024, 0.02))
        block.apply_translation([x, 0.0, 0.045])
        pieces.append(block)
    thumb = trimesh.creation.box(extents=(0.03, 0.026, 0.035))
    thumb.apply_translation([-0.05, 0.0, 0.0])
    pieces.append(thumb)
    path = folder / "meshes" / "pieced_palm.stl"
    trimesh.util.concatenate(pieces).export(path)
    return path
