"""Contract tests of the category generators, parametrized over the category table."""

from __future__ import annotations

import functools
import json

import numpy as np
import pytest

from cmt_core.data.categories import (
    CATEGORIES,
    LabelledMesh,
    UnknownCategoryError,
    category_names,
    generate,
    get_category,
    load_labelled,
)
from cmt_core.data.categories.labelled import LABELLED_MESH_SUFFIXES
from cmt_core.errors import MeshError

SEEDS = (0, 1, 2)
NAMES = [pytest.param(n, id=n) for n in CATEGORIES]
MAX_FACES = 20_000

PAPER_SEEN = {"binoculars", "bottle", "camera", "cylinder_bottle", "eyeglasses", "frying_pan",
              "hammer", "light_bulb", "lotion_pump", "mouse", "mug", "pen", "phone",
              "power_drill", "screwdriver", "teapot"}
PAPER_UNSEEN = {"bowl", "cup", "flashlight", "game_controller", "headphones", "knife",
                "trigger_sprayer", "wineglass"}

#: documented canonical frames, as facts that could fail: (part A, part B, axis, sign) means
#: the area-weighted centroid of A lies beyond B's along +axis (sign +1) or −axis (sign −1)
ORIENTATION = {
    "binoculars": [("lens", "eyepiece", 0, +1), ("wheel", "bridge", 2, +1)],
    "bottle": [("cap", "base", 2, +1), ("neck", "body", 2, +1)],
    "camera": [("lens", "body", 0, +1), ("grip", "body", 1, -1), ("button", "body", 2, +1)],
    "cylinder_bottle": [("cap", "base", 2, +1)],
    "eyeglasses": [("rim", "temple", 1, +1), ("lens", "temple", 1, +1)],
    "frying_pan": [("handle", "interior", 0, +1), ("rim", "base", 2, +1)],
    "hammer": [("head", "grip", 2, +1), ("handle", "grip", 2, +1)],
    "light_bulb": [("bulb", "base", 2, +1)],
    "lotion_pump": [("pump", "body", 2, +1), ("nozzle", "pump", 0, +1)],
    "mouse": [("button", "body", 0, +1), ("wheel", "body", 0, +1), ("button", "body", 2, +1)],
    "mug": [("handle", "body", 0, +1), ("rim", "base", 2, +1)],
    "pen": [("tip", "body", 0, +1), ("grip", "body", 0, +1)],
    "phone": [("screen", "camera", 2, +1)],
    "power_drill": [("chuck", "body", 0, +1), ("battery", "body", 2, -1), ("trigger", "handle", 0, +1)],
    "screwdriver": [("tip", "handle", 0, +1), ("shaft", "handle", 0, +1)],
    "teapot": [("spout", "body", 0, +1), ("handle", "body", 0, -1), ("knob", "body", 2, +1)],
    "bowl": [("rim", "base", 2, +1)],
    "cup": [("rim", "base", 2, +1)],
    "flashlight": [("lens", "tail", 0, +1), ("head", "body", 0, +1)],
    "game_controller": [("grip", "body", 1, -1), ("trigger", "body", 1, +1), ("joystick", "body", 2, +1)],
    "headphones": [("headband", "earcup", 2, +1)],
    "knife": [("blade", "handle", 0, +1)],
    "trigger_sprayer": [("head", "body", 2, +1), ("nozzle", "neck", 0, +1), ("trigger", "neck", 0, +1)],
    "wineglass": [("rim", "stem", 2, +1), ("stem", "base", 2, +1)],
}


@functools.lru_cache(maxsize=None)
def instances(name: str) -> tuple[LabelledMesh, ...]:
    """The instances of SEEDS, generated once per test session (do not mutate)."""
    return tuple(generate(name, seed) for seed in SEEDS)


def centroid(lm: LabelledMesh, part: str) -> np.ndarray:
    mask = lm.part_mask(part)
    w = lm.mesh.area_faces[mask]
    return (lm.mesh.triangles_center[mask] * w[:, None]).sum(0) / w.sum()


# ----------------------------------------------------------------------------- the table


def test_split_is_the_papers():
    assert set(category_names("seen")) == PAPER_SEEN
    assert set(category_names("unseen")) == PAPER_UNSEEN
    assert len(CATEGORIES) == 24


@pytest.mark.parametrize("name", NAMES)
def test_spec_is_consistent(name):
    spec = CATEGORIES[name]
    assert spec.name == name
    assert len(set(spec.parts)) == len(spec.parts)
    assert set(spec.mandatory) <= set(spec.parts) and spec.mandatory
    for lo, hi in spec.extents:
        assert 0 < lo < hi < 1.0  # metres: nothing here is a metre long
    assert spec.orientation
    assert name in ORIENTATION, "add the category's orientation facts to this test"


def test_names_are_normalized():
    assert get_category("Cylinder bottle") is CATEGORIES["cylinder_bottle"]
    assert get_category("  game-controller ") is CATEGORIES["game_controller"]


def test_unknown_category_lists_the_known_ones():
    with pytest.raises(UnknownCategoryError, match=r"'spoon'.*known categories: .*mug"):
        generate("spoon", 0)


@pytest.mark.parametrize("seed", [-1, 1.5, "3", True])
def test_bad_seed_is_refused(seed):
    with pytest.raises(ValueError, match="non-negative int"):
        generate("mug", seed)


def test_generator_accepts_a_numpy_generator():
    a = generate("cup", np.random.default_rng(7))
    b = generate("cup", np.random.default_rng(7))
    assert a.seed is None
    assert np.array_equal(a.mesh.vertices, b.mesh.vertices)


# ----------------------------------------------------------------------------- geometry


@pytest.mark.parametrize("name", NAMES)
def test_watertight_single_volume(name):
    for lm in instances(name):
        assert lm.mesh.is_watertight, f"{name} #{lm.seed} is not watertight"
        assert lm.mesh.is_volume, f"{name} #{lm.seed} is not a volume"
        assert lm.mesh.body_count == 1, f"{name} #{lm.seed} has {lm.mesh.body_count} pieces"
        assert len(lm.mesh.faces) <= MAX_FACES


@pytest.mark.parametrize("name", NAMES)
def test_real_scale_and_centred(name):
    spec = CATEGORIES[name]
    lo = np.array([r[0] for r in spec.extents])
    hi = np.array([r[1] for r in spec.extents])
    for lm in instances(name):
        ext = lm.mesh.extents
        assert np.all(ext >= lo - 1e-6) and np.all(ext <= hi + 1e-6), \
            f"{name} #{lm.seed}: extents {np.round(ext, 4)} m outside {spec.extents}"
        assert np.allclose(lm.mesh.bounds.mean(0), 0.0, atol=1e-9)


@pytest.mark.parametrize("name", NAMES)
def test_canonical_orientation(name):
    for lm in instances(name):
        present = set(lm.present_parts())
        for a, b, axis, sign in ORIENTATION[name]:
            if a in present and b in present:
                da = sign * (centroid(lm, a)[axis] - centroid(lm, b)[axis])
                assert da > 0, f"{name} #{lm.seed}: {a} should lie beyond {b} along {'+-'[sign < 0]}{'xyz'[axis]}"


# ----------------------------------------------------------------------------- labels


@pytest.mark.parametrize("name", NAMES)
def test_every_face_labelled_and_mandatory_parts_present(name):
    spec = CATEGORIES[name]
    for lm in instances(name):
        assert lm.face_labels.shape == (len(lm.mesh.faces),)
        assert lm.face_labels.min() >= 0 and lm.face_labels.max() < len(spec.parts)
        assert lm.part_names == spec.parts
        areas = lm.part_areas()
        for part in spec.mandatory:
            assert areas.get(part, 0.0) > 1e-6, f"{name} #{lm.seed} lacks {part!r}"


OPTIONAL = [pytest.param(n, id=n) for n, s in CATEGORIES.items() if s.optional]


@pytest.mark.parametrize("name", OPTIONAL)
def test_optional_parts_appear_in_some_instances(name):
    spec = CATEGORIES[name]
    seen: set[str] = set()
    for seed in range(10):
        seen |= set(generate(name, seed).present_parts())
        if set(spec.optional) <= seen:
            break
    assert set(spec.optional) <= seen, f"{name}: {set(spec.optional) - seen} never generated"


def test_labels_follow_the_geometry():
    # the mug's interior faces point inwards-up, its base faces down
    lm = instances("mug")[0]
    n = lm.mesh.face_normals
    assert n[lm.part_mask("base"), 2].mean() < -0.5
    inner = lm.part_mask("interior")
    floor = inner & (n[:, 2] > 0.9)
    assert floor.any()
    radial = (lm.mesh.triangles_center[:, :2] * n[:, :2]).sum(1)
    wall = inner & (np.abs(n[:, 2]) < 0.3)
    assert (radial[wall] < 0).mean() > 0.95  # interior walls face the axis


# ----------------------------------------------------------------------------- seeds


@pytest.mark.parametrize("name", NAMES)
def test_seeds_give_visibly_different_instances(name):
    a, b, c = instances(name)
    assert a.params != b.params != c.params
    continuous = [k for k, v in a.params.items() if isinstance(v, float)]
    assert len(continuous) >= 3  # ≥ 3 continuous parameters: unboundedly many instances
    spread = np.ptp([lm.mesh.extents for lm in (a, b, c)], axis=0)
    assert spread.max() > 1e-3, f"{name}: seeds 0-2 differ by < 1 mm in size"


@pytest.mark.parametrize("name", NAMES)
def test_same_seed_same_mesh(name):
    a = instances(name)[0]
    b = generate(name, SEEDS[0])
    assert np.array_equal(a.mesh.vertices, b.mesh.vertices)
    assert np.array_equal(a.mesh.faces, b.mesh.faces)
    assert np.array_equal(a.face_labels, b.face_labels)
    assert a.params == b.params
    json.dumps(a.params)  # JSON-ready


# ----------------------------------------------------------------------------- files


@pytest.mark.parametrize("suffix", LABELLED_MESH_SUFFIXES)
def test_save_and_load_round_trip(tmp_path, suffix):
    lm = instances("teapot")[1]
    path = lm.save(tmp_path / f"teapot{suffix}")
    assert path.is_file() and path.with_suffix(".json").is_file()
    assert not list(tmp_path.glob(".*.tmp"))  # atomic writes leave no temporaries
    back = load_labelled(path)
    assert back.category == "teapot" and back.seed == lm.seed
    assert back.part_names == lm.part_names and back.params == lm.params
    assert np.array_equal(back.face_labels, lm.face_labels)
    assert np.array_equal(back.mesh.faces, lm.mesh.faces)
    assert np.allclose(back.mesh.vertices, lm.mesh.vertices, atol=1e-9)
    assert back.mesh.is_watertight


def test_load_refuses_mismatched_or_missing_sidecar(tmp_path):
    lm = instances("mug")[0]
    path = lm.save(tmp_path / "mug.ply")
    meta = json.loads(path.with_suffix(".json").read_text())
    meta["face_labels"] = meta["face_labels"][:-1]
    path.with_suffix(".json").write_text(json.dumps(meta))
    with pytest.raises(MeshError, match="do not belong together"):
        load_labelled(path)
    path.with_suffix(".json").unlink()
    with pytest.raises(MeshError, match="sidecar"):
        load_labelled(path)


def test_save_refuses_unknown_format(tmp_path):
    """A labelled mesh is saved only as .ply or .obj (LABELLED_MESH_SUFFIXES), a subset of
    the meshes cmt reads (file_kinds.MESH_SUFFIXES): every other one is refused, and nothing
    is written."""
    from cmt_core.data.categories import labelled
    from cmt_core.file_kinds import MESH_SUFFIXES

    assert set(LABELLED_MESH_SUFFIXES) == {".ply", ".obj"} and set(LABELLED_MESH_SUFFIXES) < set(MESH_SUFFIXES)
    assert not hasattr(labelled, "MESH_SUFFIXES"), "one name, one meaning: MESH_SUFFIXES is file_kinds'"
    for suffix in sorted(set(MESH_SUFFIXES) - set(LABELLED_MESH_SUFFIXES)) + [".npz"]:
        with pytest.raises(MeshError, match=r"\.ply.*\.obj"):
            instances("mug")[0].save(tmp_path / f"mug{suffix}")
    assert not list(tmp_path.iterdir())
