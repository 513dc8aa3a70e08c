"""`cmt hands new` (an installable package that passes the contract), fitted primitives for
mesh collisions, `cmt hands fit-primitives` and `cmt hands show`. The tree guess itself:
``test_hand_guess.py``."""

from __future__ import annotations

import argparse
import importlib.util
import json
import sys
from pathlib import Path

import numpy as np
import pytest

import hand_urdfs
from cmt_core import build_registry
from cmt_core.cli import main as cli_main
from cmt_core.hands.description import HandDescription, parse_urdf
from cmt_core.hands.guess import guess_hand
from cmt_core.hands.primitives import KIND_CODES
from cmt_core.parts import PART_NAMES
from cmt_core.testing import HandContractTests

REPO = Path(__file__).resolve().parents[1]
INSPIRE_URDF = REPO / "plugins/hands/inspire/inspire_right.urdf"


def registry_of_package(root: Path, module: str):
    """A registry holding the generated package's hook, loaded from its folder (no pip install)."""
    spec = importlib.util.spec_from_file_location(module, root / module / "__init__.py",
                                                  submodule_search_locations=[str(root / module)])
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return build_registry(autoload=False, builtins=False, plugins=[mod])


@pytest.fixture(scope="module")
def inspire_package(tmp_path_factory):
    out = tmp_path_factory.mktemp("new") / "cmt-inspire-gen"
    code = cli_main(["hands", "new", "--urdf", str(INSPIRE_URDF), "--name", "inspire_gen",
                     "--out", str(out)])
    assert code == 0
    return out


def test_new_package_layout(inspire_package):
    import tomllib

    py = tomllib.loads((inspire_package / "pyproject.toml").read_text())
    assert py["project"]["entry-points"]["cmt"] == {"inspire_gen": "cmt_inspire_gen"}
    data = py["tool"]["setuptools"]["package-data"]["cmt_inspire_gen"]
    assert {"*.toml", "*.urdf", "meshes/**/*"} <= set(data)
    pkg = inspire_package / "cmt_inspire_gen"
    assert (pkg / "inspire_gen.urdf").is_file() and (pkg / "inspire_gen.toml").is_file()
    assert "HandContractTests" in (inspire_package / "tests" / "test_inspire_gen_contract.py").read_text()
    assert (inspire_package / "inspire_gen.png").stat().st_size > 20_000


class GeneratedPackageContract(HandContractTests):
    """The contract run on a package `cmt hands new` wrote, loaded from its folder; a
    subclass gives the ``package`` fixture: (hand name, package folder)."""

    registries: dict = {}  #: hand name -> the registry of its generated package

    @pytest.fixture(scope="class")
    @classmethod
    def hand(cls, package):
        name, out = package
        cls.registries[name] = registry_of_package(out, f"cmt_{name}")
        return cls.registries[name].load_hand(name)

    def load_again(self, hand):
        return self.registries[hand.name].load_hand(hand.name)


class TestGeneratedInspirePackage(GeneratedPackageContract):
    """The package `cmt hands new` writes for the Inspire URDF passes the contract unchanged."""

    @pytest.fixture(scope="class")
    @classmethod
    def package(cls, inspire_package):
        return "inspire_gen", inspire_package


# ---------------------------------------------------------------------- a mesh-only fingertip
@pytest.fixture(scope="module")
def mesh_package(tmp_path_factory):
    urdf = hand_urdfs.mesh_fingertip_hand(tmp_path_factory.mktemp("src"))
    assert sorted(parse_urdf(urdf).mesh_only_links()) == ["index_distal", "middle_distal", "thumb_distal"]
    out = tmp_path_factory.mktemp("new") / "cmt-meshhand"
    assert cli_main(["hands", "new", "--urdf", str(urdf), "--name", "meshhand", "--out", str(out)]) == 0
    return out


def test_mesh_only_links_get_fitted_primitives(mesh_package):
    pkg = mesh_package / "cmt_meshhand"
    assert (pkg / "meshes" / "tip.stl").is_file()
    desc = HandDescription.from_file(pkg / "meshhand.toml")
    assert set(desc.fitted) == {"index_distal", "middle_distal", "thumb_distal"}
    assert all(rec["worst_mm"] < 3.0 for rec in desc.fitted.values())
    facts = parse_urdf(pkg / "meshhand.urdf")
    assert facts.mesh_only_links() == [] and {p.link for p in facts.primitives} >= set(desc.fitted)
    assert desc.link_parts["thumb_distal"] == PART_NAMES.index("thumb_distal")


class TestGeneratedMeshHandPackage(GeneratedPackageContract):
    """A hand whose fingertips collide only by meshes passes the contract after `cmt hands new`."""

    @pytest.fixture(scope="class")
    @classmethod
    def package(cls, mesh_package):
        return "meshhand", mesh_package


# ---------------------------------------------------------------------- other families
def convex_palm_hand(folder: Path) -> Path:
    """The Ability-like hand of :func:`hand_urdfs.mesh_palm_five_finger_hand` with a palm that
    no union of boxes, cylinders, capsules and spheres follows within the tolerance: two convex
    pieces, a slab tapering towards the knuckles and a tetrahedral pad on the little finger's
    side (an 8-vertex and a 4-vertex hull)."""
    trimesh = pytest.importorskip("trimesh")
    urdf = hand_urdfs.mesh_palm_five_finger_hand(folder)
    trimesh.util.concatenate(convex_palm_pieces()).export(folder / "meshes" / "palm.stl")
    return urdf


def convex_palm_pieces() -> list:
    """The two pieces of :func:`convex_palm_hand`'s palm (trimesh hulls, the palm link's frame)."""
    import trimesh

    slab = [(sx * 0.0425, sy * 0.015, 0.0) for sx in (-1, 1) for sy in (-1, 1)]
    slab += [(sx * 0.03, sy * 0.004 + 0.008, 0.09) for sx in (-1, 1) for sy in (-1, 1)]
    pad = [(0.03, -0.012, 0.005), (0.03, 0.012, 0.005), (0.03, 0.0, 0.045), (0.06, 0.0, 0.02)]
    return [trimesh.Trimesh(np.array(v, dtype=float)).convex_hull for v in (slab, pad)]


FAMILIES = {
    "opposed3": hand_urdfs.opposed_three_finger_hand,
    "flat3": lambda folder: hand_urdfs.opposed_three_finger_hand(folder, flat=True),
    "flapped5": lambda folder: hand_urdfs.wristed_five_finger_hand(folder, fingers_on_flap=True),
    "wristed5": hand_urdfs.wristed_five_finger_hand,
    "meshpalm5": hand_urdfs.mesh_palm_five_finger_hand,
    "convexpalm5": convex_palm_hand,
}


@pytest.fixture(scope="module", params=list(FAMILIES))
def family_package(request, tmp_path_factory):
    name = request.param
    urdf = FAMILIES[name](tmp_path_factory.mktemp("src"))
    out = tmp_path_factory.mktemp("new") / f"cmt-{name}"
    assert cli_main(["hands", "new", "--urdf", str(urdf), "--name", name, "--out", str(out), "--json"]) == 0
    return name, out


class TestGeneratedFamilyPackages(GeneratedPackageContract):
    """Generated packages of other hand families pass the contract unchanged."""

    @pytest.fixture(scope="class")
    @classmethod
    def package(cls, family_package):
        return family_package


def test_installed_package_registers_through_its_entry_point(tmp_path, monkeypatch):
    """pip installs the generated package with its TOML, URDF and meshes (the convex pieces
    written for its palm included), and cmt finds the hand through the entry point, loading
    the files from the installed copy."""
    import subprocess

    pytest.importorskip("setuptools")  # the build backend, used offline (--no-build-isolation)
    urdf = convex_palm_hand(tmp_path / "src")
    out = tmp_path / "cmt-meshpalm5"
    assert cli_main(["hands", "new", "--urdf", str(urdf), "--name", "meshpalm5", "--out", str(out)]) == 0
    target = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "--no-build-isolation", "--no-index", "-q",
                    "--target", str(target), str(out)], check=True, capture_output=True)
    installed = target / "cmt_meshpalm5"
    assert {p.name for p in installed.iterdir()} >= {"__init__.py", "meshpalm5.toml", "meshpalm5.urdf", "meshes"}
    assert sorted(p.name for p in (installed / "meshes").iterdir()) == ["convex", "distal.stl", "palm.stl", "wrist.stl"]
    assert sorted(p.name for p in (installed / "meshes" / "convex").iterdir()) == ["palm_base_0.obj", "palm_base_1.obj"]
    monkeypatch.syspath_prepend(str(target))
    try:
        registry = build_registry()
        spec = registry.hand_spec("meshpalm5")
        assert (spec.plugin, spec.distribution) == ("meshpalm5", "cmt-meshpalm5 0.1.0")
        hand = spec.load(surface_points=128)
        assert Path(hand.urdf_path()).resolve() == (installed / "meshpalm5.urdf").resolve()
    finally:
        sys.modules.pop("cmt_meshpalm5", None)


def test_show_names_approximated_and_unmodelled_links(family_package, capsys):
    from cmt_core.cli.hands import show

    name, out = family_package
    registry = registry_of_package(out, f"cmt_{name}")
    args = argparse.Namespace(name=name, picture=None, json=False)
    assert show(registry, args) == 0
    text = capsys.readouterr().out
    hand = registry.load_hand(name)
    for link, rec in hand.approximated.items():
        line = next(l for l in text.splitlines() if l.strip().startswith(f"{link}:") or f"approximated: {link}:" in l)
        assert f"worst deviation {float(rec['worst_mm']):.1f} mm" in line and "written into the URDF" in line
    for link in hand.unmodelled_meshes:
        assert f"{link}: collides by mesh in the URDF" in text
    assert ("approximated: none" in text) == (not hand.approximated and not hand.unmodelled_meshes)


def test_fits_beyond_the_tolerance_are_flagged():
    """A link whose primitives stay further from its mesh than the fit aims for (the Ability
    palm as primitives alone: 7.8 mm) says so where the generator explains its fits and in
    `cmt hands show`; one within the tolerance does not."""
    from cmt_core.cli.hands import _approximated_lines
    from cmt_core.hands.fit import FIT_TOLERANCE
    from cmt_core.hands.new_package import beyond_tolerance

    aim = FIT_TOLERANCE * 1000
    assert beyond_tolerance(aim, 1) == "" and beyond_tolerance(aim - 0.1, 3) == ""
    note = beyond_tolerance(aim + 3.8, 10)
    assert f"more than the {aim:.0f} mm aimed for" in note and "10 primitives" in note
    info = {"approximated": {"palm": {"kind": "+".join(["capsule"] * 10), "worst_mm": aim + 3.8, "where": "urdf"},
                             "tip": {"kind": "capsule", "worst_mm": aim - 0.1, "where": "urdf"}},
            "unmodelled_meshes": ()}
    palm, tip = _approximated_lines(info)
    assert f"worst deviation {aim + 3.8:.1f} mm, more than the {aim:.0f} mm aimed for" in palm
    assert "aimed for" not in tip
    assert "10 primitives (10 capsules) fitted to" in palm and "the same primitives" in palm
    # a link that keeps its mesh's convex pieces is named as such, not as primitives
    convex = {"approximated": {"palm": {"kind": "+".join(["convex piece"] * 5), "worst_mm": 1.6, "where": "urdf"}},
              "unmodelled_meshes": ()}
    (line,) = _approximated_lines(convex)
    assert line.startswith("palm: 5 convex pieces kept from its collision mesh, worst deviation 1.6 mm")
    assert "the same convex pieces" in line and "primitives" not in line


def test_generated_package_explains_its_fits(family_package):
    name, out = family_package
    desc = HandDescription.from_file(out / f"cmt_{name}" / f"{name}.toml")
    facts = parse_urdf(desc.urdf)
    mapped = set(desc.link_parts)
    assert not (set(facts.mesh_links()) & mapped), "no mapped link keeps a mesh collision in the written URDF"
    assert all(rec["worst_mm"] < 1.0 for rec in desc.fitted.values()), desc.fitted
    assert "aimed for" not in desc.path.read_text(), "a fit within the tolerance carries no warning"


def test_mesh_only_fingertip_is_fitted_at_load(tmp_path):
    """Loading a description over the mesh URDF directly fits the mesh and says how close."""
    from cmt_core.hands.urdf_hand import URDFHand

    urdf = hand_urdfs.mesh_fingertip_hand(tmp_path)
    guess = guess_hand(urdf, "meshhand")
    hand = URDFHand(guess.description(tmp_path / "meshhand.toml"), surface_points=256)
    assert set(hand.approximated) == {"index_distal", "middle_distal", "thumb_distal"}
    assert all(r["where"] == "load" and 0 < r["worst_mm"] < 3.0 for r in hand.approximated.values())
    assert (hand.surface_parts == PART_NAMES.index("index_distal")).sum() > 10, "the fitted fingertip carries surface points"


# ---------------------------------------------------------------------- cmt hands show
def test_show_picture_and_positions_match_fk(tmp_path, capsys):
    picture = tmp_path / "inspire.png"
    assert cli_main(["hands", "show", "inspire", "--picture", str(picture), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert picture.stat().st_size > 20_000
    from PIL import Image

    pixels = np.asarray(Image.open(picture).convert("RGB")).reshape(-1, 3)
    assert len(np.unique(pixels // 32, axis=0)) >= 8, "the picture shows parts in several colours"
    hand = build_registry().load_hand("inspire")
    state = hand.forward(hand.make_pose(batch_size=1))
    rows = {(r["kind"], r["name"]): r["xyz"] for r in info["open_pose_positions"]}
    for i, name in enumerate(hand.keypoint_names):
        assert np.allclose(rows[("keypoint", name)], state.keypoints[0, i].tolist(), atol=1e-6)
    for i, name in enumerate(hand.link_names):
        assert np.allclose(rows[("link", name)], state.link_transforms[0, i, :3, 3].tolist(), atol=1e-6)
    assert info["approximated"] == {}


def test_show_prints_positions_and_approximations(capsys):
    assert cli_main(["hands", "show", "inspire"]) == 0
    out = capsys.readouterr().out
    assert "approximated: none" in out
    hand = build_registry().load_hand("inspire")
    tip = hand.forward(hand.make_pose(batch_size=1)).keypoints[0, hand.keypoint_names.index("index_tip")]
    line = next(l for l in out.splitlines() if l.split()[:2] == ["keypoint", "index_tip"])
    assert np.allclose([float(v) for v in line.split()[2:5]], tip.tolist(), atol=1e-4)


@pytest.mark.parametrize("shape", ["box", "cylinder", "sphere", "capsule"])
def test_fitted_primitive_matches_a_primitive_mesh(shape, tmp_path):
    """A mesh that is a primitive, moved and turned in its link, is fitted by that primitive."""
    trimesh = pytest.importorskip("trimesh")
    from cmt_core.hands.fit import fit_primitive, mesh_samples

    mesh = {"box": lambda: trimesh.creation.box(extents=(0.03, 0.012, 0.05)),
            "cylinder": lambda: trimesh.creation.cylinder(radius=0.02, height=0.01, sections=48),
            "sphere": lambda: trimesh.creation.icosphere(subdivisions=3, radius=0.012),
            "capsule": lambda: trimesh.creation.capsule(height=0.03, radius=0.009, count=[24, 24])}[shape]()
    turn = trimesh.transformations.rotation_matrix(0.4, [1.0, 2.0, 0.5])
    turn[:3, 3] = (0.01, -0.02, 0.03)
    mesh.apply_transform(turn)
    prim, mean, worst = fit_primitive("l", mesh_samples(mesh), mesh=mesh)
    assert prim.kind == shape and worst < 0.0006, (prim, worst)
    assert np.allclose(prim.origin_matrix()[:3, 3], turn[:3, 3], atol=5e-4)


def test_mesh_of_convex_pieces_gets_a_primitive_each(tmp_path):
    """A palm written as overlapping convex pieces (a slab, knuckle blocks, a thumb block) is
    one box per piece, not one box around them all; where two pieces overlap the faces inside
    the solid are not counted as its surface."""
    trimesh = pytest.importorskip("trimesh")
    from cmt_core.hands.fit import FIT_TOLERANCE, fit_primitive, fit_primitives, mesh_samples

    mesh = trimesh.load(hand_urdfs.pieced_palm_mesh(tmp_path), force="mesh")
    _, _, one_worst = fit_primitive("palm", mesh_samples(mesh), mesh=mesh)
    assert one_worst > FIT_TOLERANCE, "one box around the pieces is further than the tolerance"
    prims, mean, worst = fit_primitives("palm", mesh)
    assert len(prims) == 6 and {p.kind for p in prims} == {"box"} and worst < 0.001, (prims, worst)


def test_one_primitive_where_one_fits(tmp_path):
    trimesh = pytest.importorskip("trimesh")
    from cmt_core.hands.fit import fit_primitives

    mesh = trimesh.creation.capsule(height=0.03, radius=0.009, count=[24, 24])
    prims, _, worst = fit_primitives("l", mesh)
    assert [p.kind for p in prims] == ["capsule"] and worst < 0.0006


@pytest.mark.parametrize("mesh, most_mm, convex", [("ability_hand/meshes/collision/FB_palm_ref_MIR.obj", 8.0, False),
                                                   ("ability_hand/meshes/collision/FB_palm_ref_MIR.obj", 2.0, True),
                                                   ("barrett_hand/meshes/collision/base_link_cylinder.obj", 1.0, True),
                                                   ("schunk_hand/meshes/collision/finger_tip.obj", 5.0, False)])
def test_real_collision_meshes_fit_closely(mesh, most_mm, convex, reference_dir):
    """Real third-party collision meshes (convex decompositions with overlapping and flat
    pieces): the Ability palm, one capsule 30 mm off at worst, comes within 8 mm as a union of
    primitives and within 2 mm as its own five convex pieces (``convex``, as `cmt hands new`
    fits); the Barrett palm (a cylinder meshed apart from its caps, which primitives follow)
    and the SVH fingertip within 1 and 5 mm."""
    trimesh = pytest.importorskip("trimesh")
    from cmt_core.hands.fit import fit_primitives

    path = reference_dir / "hands" / mesh
    if not path.is_file():
        pytest.skip(f"{path} is not present")
    prims, _, worst = fit_primitives("l", trimesh.load(path, force="mesh"), convex=convex)
    assert worst * 1000 < most_mm, (len(prims), worst)
    if "barrett" in mesh:
        assert "convex" not in {p.kind for p in prims}, "primitives within the tolerance are kept"
    if convex and "ability" in mesh:
        assert [p.kind for p in prims] == ["convex"] * 5


def test_fit_primitives_command(tmp_path, capsys):
    urdf = hand_urdfs.mesh_fingertip_hand(tmp_path)
    out = tmp_path / "fitted.urdf"
    assert cli_main(["hands", "fit-primitives", "--urdf", str(urdf), "--out", str(out), "--json"]) == 0
    fits = json.loads(capsys.readouterr().out)["fits"]
    assert set(fits) == {"index_distal", "middle_distal", "thumb_distal"}
    assert all(f["kind"] == "capsule" and len(f["primitives"]) == 1 and abs(f["primitives"][0]["dims"][0] - 0.008) < 0.001
               for f in fits.values())
    assert parse_urdf(out).mesh_only_links() == []


def test_fit_primitives_command_keeps_convex_pieces_when_asked(tmp_path, capsys):
    """A palm no primitives follow: ``--convex`` keeps its two pieces (written as OBJ files the
    URDF names); without it the palm stays primitives, further off its mesh."""
    urdf = convex_palm_hand(tmp_path / "src")
    out = tmp_path / "fitted" / "hand.urdf"
    out.parent.mkdir()
    assert cli_main(["hands", "fit-primitives", "--urdf", str(urdf), "--out", str(out), "--convex", "--json"]) == 0
    fits = json.loads(capsys.readouterr().out)["fits"]
    palm = [f for f in fits.values() if any(p["kind"] == "convex" for p in f["primitives"])]
    assert len(palm) == 1 and [p["kind"] for p in palm[0]["primitives"]] == ["convex", "convex"]
    assert palm[0]["worst_mm"] < 1.0
    written = sorted(p.name for p in (out.parent / "meshes" / "convex").iterdir())
    assert len(written) == 2 and all(n.endswith(".obj") for n in written)
    assert parse_urdf(out).mesh_only_links() == []
    assert cli_main(["hands", "fit-primitives", "--urdf", str(urdf), "--json"]) == 0
    plain = json.loads(capsys.readouterr().out)["fits"]
    same = plain[next(k for k, f in fits.items() if f is palm[0])]
    assert all(p["kind"] != "convex" for p in same["primitives"]) and same["worst_mm"] > palm[0]["worst_mm"]


def test_dotted_link_and_joint_names_survive_the_toml(tmp_path):
    """Allegro-style names (``link_3.0``) are written as quoted keys and read back whole; a
    bare dotted key is refused with the fix."""
    from cmt_core.errors import DescriptionError

    urdf = hand_urdfs.mesh_fingertip_hand(tmp_path / "src")
    text = urdf.read_text()
    for old, new in (("index_proximal", "link_1.0"), ("index_distal", "link_2.0"), ("index_j1", "joint_1.0")):
        text = text.replace(f'"{old}"', f'"{new}"')
    urdf.write_text(text)
    out = tmp_path / "cmt-dotted"
    assert cli_main(["hands", "new", "--urdf", str(urdf), "--name", "dotted", "--out", str(out), "--json"]) == 0
    toml = out / "cmt_dotted" / "dotted.toml"
    desc = HandDescription.from_file(toml)
    assert desc.link_parts["link_2.0"] == PART_NAMES.index("index_distal") and "joint_1.0" in desc.open_pose
    bare = toml.read_text().replace('"link_2.0" = "index_distal"', 'link_2.0 = "index_distal"')
    toml.write_text(bare)
    with pytest.raises(DescriptionError, match=r'\[links\] link_2\.0 was read as a nested table.*"link_2\.0" = "index_distal"'):
        HandDescription.from_file(toml)


def test_example_plugin_matches_what_hands_new_writes(tmp_path):
    """examples/hand_plugin is checked against `cmt hands new` on its own URDF: the same entry
    point group and package data, and a guessed description consistent with the shipped one
    (the part-by-part agreement is in test_hand_guess.py)."""
    import tomllib

    example = REPO / "examples" / "hand_plugin"
    out = tmp_path / "cmt-gripper3-gen"
    assert cli_main(["hands", "new", "--urdf", str(example / "cmt_gripper3" / "gripper3.urdf"), "--name", "gripper3",
                     "--out", str(out), "--json"]) == 0
    shipped = tomllib.loads((example / "pyproject.toml").read_text())
    generated = tomllib.loads((out / "pyproject.toml").read_text())
    assert shipped["project"]["entry-points"]["cmt"] == generated["project"]["entry-points"]["cmt"]
    assert shipped["tool"]["setuptools"]["packages"] == generated["tool"]["setuptools"]["packages"]
    ships = set(shipped["tool"]["setuptools"]["package-data"]["cmt_gripper3"])
    assert {"*.toml", "*.urdf"} <= ships
    written = HandDescription.from_file(example / "cmt_gripper3" / "gripper3.toml")
    guessed = HandDescription.from_file(out / "cmt_gripper3" / "gripper3.toml")
    colliding = {p.link for p in parse_urdf(written.urdf).primitives}
    assert {l: p for l, p in guessed.link_parts.items() if l in colliding} == written.link_parts
    assert sum(k.fingertip for k in guessed.keypoints) == sum(k.fingertip for k in written.keypoints) == 3
    assert float(np.dot(guessed.palm.normal, written.palm.normal)) > 0.98


# ---------------------------------------------------------------------- convex pieces
@pytest.fixture(scope="module")
def convex_package(tmp_path_factory):
    """(hand, package folder) of `cmt hands new` on :func:`convex_palm_hand`."""
    urdf = convex_palm_hand(tmp_path_factory.mktemp("src"))
    out = tmp_path_factory.mktemp("new") / "cmt-convex5"
    assert cli_main(["hands", "new", "--urdf", str(urdf), "--name", "convex5", "--out", str(out), "--json"]) == 0
    return registry_of_package(out, "cmt_convex5").load_hand("convex5"), out


def _palm_frame_points(hand, n: int, seed: int = 0):
    """Random points about the palm at the open pose: (world (1, n, 3), palm-link frame (n, 3))."""
    import torch

    state = hand.forward(hand.make_pose(batch_size=1))
    T = state.link_transforms[0, hand.link_names.index("palm_base")].double().numpy()
    local = np.random.default_rng(seed).uniform((-0.05, -0.02, -0.01), (0.07, 0.02, 0.1), size=(n, 3))
    world = local @ T[:3, :3].T + T[:3, 3]
    return state, torch.as_tensor(world, dtype=hand.dtype)[None], local


def test_convex_pieces_are_written_and_read_back(convex_package):
    """Where primitives stay over the tolerance, `cmt hands new` keeps the mesh's convex pieces:
    one OBJ and one ``cmt_convex_N`` collision each; the written URDF reads back as ``convex``
    primitives, and the hand's distances to them are those of the source pieces' hulls
    (exact inside; outside never more than the true distance)."""
    import xml.etree.ElementTree as ET

    import torch
    import trimesh

    hand, out = convex_package
    pkg = out / "cmt_convex5"
    desc = HandDescription.from_file(pkg / "convex5.toml")
    assert desc.fitted["palm_base"]["kind"] == "convex piece+convex piece" and desc.fitted["palm_base"]["worst_mm"] < 1.0
    link = next(l for l in ET.parse(pkg / "convex5.urdf").getroot().findall("link") if l.get("name") == "palm_base")
    cols = link.findall("collision")
    assert [c.get("name") for c in cols] == ["cmt_convex_0", "cmt_convex_1"]
    files = [c.find("geometry/mesh").get("filename") for c in cols]
    assert all(f.startswith("meshes/convex/") and (pkg / f).is_file() for f in files)

    facts = parse_urdf(pkg / "convex5.urdf")
    assert "palm_base" not in facts.mesh_links()
    pieces = [p for p in facts.primitives if p.link == "palm_base"]
    assert [p.kind for p in pieces] == ["convex", "convex"] and sorted(len(p.vertices) for p in pieces) == [4, 8]

    state, world, local = _palm_frame_points(hand, 1500)
    m = [i for i, l in enumerate(hand.primitive_links.tolist()) if hand.link_names[l] == "palm_base"]
    assert len(m) == 2 and (hand.primitive_kinds[m] == KIND_CODES["convex"]).all()
    ours = hand.primitive_distances(world, state.link_transforms)[0, m].double().min(0).values.numpy()
    ref = np.min([-trimesh.proximity.signed_distance(piece, local) for piece in convex_palm_pieces()], axis=0)
    inside = ref < -1e-5
    assert 200 < inside.sum() < len(ref) - 200
    assert np.abs(ours[inside] - ref[inside]).max() < 2e-5  # float32 model, trimesh's query to micrometres
    assert (ours[~inside] > -2e-5).all() and (ours[~inside] <= ref[~inside] + 2e-5).all()
    with torch.no_grad():
        whole = hand.signed_distance(state, world)[0].double().numpy()
    assert (whole <= ours + 1e-7).all(), "the hand's signed distance is the least over its primitives"


def test_sapien_mounts_the_convex_pieces(convex_package):
    """SAPIEN (CPU physics) loads the written URDF with one convex shape per convex piece, on
    the same link, with the piece's own vertices."""
    sapien = pytest.importorskip("sapien")
    from cmt_plugins.simulators.sapien_sim.mounting import convex_shape_count, mounted_urdf

    hand, out = convex_package
    urdf = out / "cmt_convex5" / "convex5.urdf"
    assert convex_shape_count(urdf) == {"palm_base": 2}
    mount, _ = mounted_urdf(urdf, out / "mounted")
    scene = sapien.Scene([sapien.physx.PhysxCpuSystem()])
    loader = scene.create_urdf_loader()
    loader.fix_root_link = True
    robot = loader.load(str(mount))
    links = {l.get_name(): l for l in robot.get_links()}
    shapes = [s for s in links["palm_base"].get_collision_shapes()
              if isinstance(s, sapien.physx.PhysxCollisionShapeConvexMesh)]
    assert len(shapes) == 2
    model = [p for p in parse_urdf(urdf).primitives if p.link == "palm_base"]
    for shape in shapes:
        pose = shape.get_local_pose().to_transformation_matrix()
        v = np.asarray(shape.get_vertices(), dtype=np.float64) * np.asarray(shape.get_scale()) @ pose[:3, :3].T + pose[:3, 3]
        assert any(len(v) == len(p.vertices) and np.abs(np.sort(v, 0) - np.sort(np.asarray(p.vertices) @
                   p.origin_matrix()[:3, :3].T + p.origin_matrix()[:3, 3], 0)).max() < 1e-6 for p in model)


def test_self_collision_with_convex_pieces(convex_package):
    """Fingers curled into the tapered palm press into its convex piece: the self-penetration
    term sees it, as deep as trimesh measures that point inside the source piece, with a
    gradient on the finger joints; at the open pose nothing penetrates."""
    import torch
    import trimesh

    from cmt_core.synthesis.self_collision import self_collision_for

    hand, _ = convex_package
    term = self_collision_for(hand)
    convex = hand.primitive_kinds == KIND_CODES["convex"]
    assert term.mask[convex].any(), "finger points are checked against the palm's convex pieces"
    _, hi = hand.joint_limits
    curled = hand.make_pose(joints=hi[None].to(hand.dtype)).requires_grad_(True)
    for pose, deep in ((hand.make_pose(batch_size=1), False), (curled, True)):
        state = hand.forward(pose)
        d = term._all(state)[0].detach()  # (M, Q)
        depth = float(torch.relu(-d[convex]).max())
        assert (depth > 0.002) == deep, depth
    m, q = divmod(int(torch.argmin(torch.where(convex[:, None], d, torch.inf)).item()), d.shape[1])
    T = state.link_transforms[0, hand.primitive_links[m]].detach().double().numpy()
    point = state.surface_points[0, term.points[q]].detach().double().numpy()
    local = (point - T[:3, 3]) @ T[:3, :3]
    ref = max(float(trimesh.proximity.signed_distance(piece, local[None])[0]) for piece in convex_palm_pieces())
    assert abs(ref - depth) < 5e-5, (ref, depth)
    energy = term(state).sum()
    (grad,) = torch.autograd.grad(energy, curled)
    fingers = [i for i, n in enumerate(hand.joint_names) if not n.startswith("thumb")]
    assert float(energy.detach()) > 0 and grad[0, 9:][fingers].abs().sum() > 0  # pose: 9 root entries, joints


def test_convex_collision_errors_name_the_file(tmp_path):
    """A ``cmt_convex`` collision whose file is missing, or flat, is refused naming the link,
    the file and the fix."""
    from cmt_core.errors import DescriptionError

    (tmp_path / "flat.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 3\nf 2 4 3\n")
    for name, match in (("missing.obj", r"link 'palm': convex piece 'missing.obj' not found; put the mesh file"),
                        ("flat.obj", r"link 'palm': convex piece 'flat.obj' is flat or empty .*not in one plane")):
        urdf = tmp_path / "hand.urdf"
        urdf.write_text(f'<robot name="h"><link name="palm"><collision name="cmt_convex_0"><geometry>'
                        f'<mesh filename="{name}"/></geometry></collision></link></robot>')
        with pytest.raises(DescriptionError, match=match):
            parse_urdf(urdf)


def test_convex_collision_origin_and_scale(tmp_path):
    """A ``cmt_convex`` collision's mesh is scaled, then placed by its origin, as URDF readers
    place any mesh: the piece's points in the link frame are ``R (s v) + t``."""
    from cmt_core.hands.primitives import convex_piece, read_convex_vertices, write_convex_obj
    from cmt_core.hands.urdf_tools import rpy_matrix

    write_convex_obj(convex_piece("l", np.mgrid[0:2, 0:2, 0:2].reshape(3, -1).T.astype(float)), tmp_path / "cube.obj")
    urdf = tmp_path / "hand.urdf"
    urdf.write_text('<robot name="h"><link name="palm"><collision name="cmt_convex_0"><origin xyz="0.01 0 0.02" '
                    'rpy="0 0 1.5707963"/><geometry><mesh filename="cube.obj" scale="0.02 0.01 0.03"/></geometry>'
                    '</collision></link></robot>')
    (piece,) = parse_urdf(urdf).primitives
    o = piece.origin_matrix()
    placed = np.asarray(piece.vertices) @ o[:3, :3].T + o[:3, 3]
    expected = read_convex_vertices(tmp_path / "cube.obj", (0.02, 0.01, 0.03)) @ rpy_matrix((0, 0, 1.5707963)).T + (0.01, 0, 0.02)
    assert piece.kind == "convex" and np.abs(np.sort(placed, 0) - np.sort(expected, 0)).max() < 1e-9
    assert np.allclose(sorted(piece.dims), (0.01, 0.02, 0.03))
