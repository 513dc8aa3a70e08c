"""The category table: the paper's 24 CapGrasp categories with its seen/unseen split (A.4).

One explicit table (:data:`CATEGORIES`), built at import from plain data; importing it runs
no generator. Frames: the bounding-box centre of every instance is at the origin; the
orientation column says where the axes point. ``extents`` are the (min, max) bounding-box
sides in metres along x, y, z that every instance falls within (tested).
"""

from __future__ import annotations

from collections.abc import Iterable

from . import containers as C
from . import devices as D
from . import tools as T
from .labelled import LabelledMesh
from .spec import CategorySpec, Split, UnknownCategoryError, normalize_name

_TABLE: tuple[CategorySpec, ...] = (
    # ------------------------------------------------------------------ seen (16)
    CategorySpec(
        "binoculars", "binoculars", "seen",
        ("body", "lens", "eyepiece", "bridge", "wheel"), ("body", "lens", "eyepiece", "bridge", "wheel"),
        "optical axes along x, objectives (lens) at +x, eyepieces at -x; barrels side by side "
        "along y; focus wheel on top (+z)",
        ((0.10, 0.16), (0.09, 0.15), (0.034, 0.07)), D.binoculars),
    CategorySpec(
        "bottle", "bottle", "seen",
        ("base", "body", "neck", "cap"), ("base", "body", "neck", "cap"),
        "axis +z, base at -z, cap at +z",
        ((0.06, 0.11), (0.06, 0.11), (0.18, 0.32)), C.bottle),
    CategorySpec(
        "camera", "camera", "seen",
        ("body", "lens", "grip", "button", "viewfinder"), ("body", "lens", "grip", "button"),
        "lens (viewing direction) along +x, body width along y, top +z; grip on the -y side "
        "(the user's right hand), shutter button on top",
        ((0.025, 0.17), (0.09, 0.155), (0.05, 0.125)), D.camera),
    CategorySpec(
        "cylinder_bottle", "cylinder bottle", "seen",
        ("base", "body", "cap"), ("base", "body", "cap"),
        "axis +z, base at -z, cap at +z",
        ((0.048, 0.085), (0.048, 0.085), (0.12, 0.27)), C.cylinder_bottle),
    CategorySpec(
        "eyeglasses", "eyeglasses", "seen",
        ("lens", "rim", "bridge", "temple"), ("lens", "rim", "bridge", "temple"),
        "unfolded; lenses in the xz-plane with the front facing +y, temples running back along "
        "-y and bending down (-z) at the ears, bridge at x = 0",
        ((0.11, 0.17), (0.12, 0.155), (0.03, 0.065)), D.eyeglasses),
    CategorySpec(
        "frying_pan", "frying pan", "seen",
        ("base", "body", "rim", "interior", "handle"), ("base", "body", "rim", "interior", "handle"),
        "pan axis +z (cooking surface up), handle towards +x",
        ((0.33, 0.52), (0.2, 0.285), (0.03, 0.14)), C.frying_pan),
    CategorySpec(
        "hammer", "hammer", "seen",
        ("head", "handle", "grip"), ("head", "handle", "grip"),
        "handle along +z (grip at -z), head on top, striking face towards +x (claw or peen -x)",
        ((0.06, 0.15), (0.02, 0.045), (0.25, 0.33)), T.hammer),
    CategorySpec(
        "light_bulb", "light bulb", "seen",
        ("bulb", "neck", "base"), ("bulb", "neck", "base"),
        "axis +z, screw base at -z, glass at +z",
        ((0.03, 0.12), (0.03, 0.12), (0.075, 0.17)), D.light_bulb),
    CategorySpec(
        "lotion_pump", "lotion pump", "seen",
        ("base", "body", "neck", "pump", "nozzle"), ("base", "body", "neck", "pump", "nozzle"),
        "axis +z, pump head at +z, nozzle pointing +x",
        ((0.05, 0.11), (0.028, 0.08), (0.13, 0.26)), C.lotion_pump),
    CategorySpec(
        "mouse", "mouse", "seen",
        ("body", "button", "wheel"), ("body", "button", "wheel"),
        "front (buttons, wheel) towards +x, top +z, long axis x",
        ((0.095, 0.13), (0.045, 0.08), (0.03, 0.05)), D.mouse),
    CategorySpec(
        "mug", "mug", "seen",
        ("base", "body", "rim", "interior", "handle"), ("base", "body", "rim", "interior", "handle"),
        "axis +z (opening up), handle towards +x",
        ((0.09, 0.14), (0.06, 0.1), (0.08, 0.11)), C.mug),
    CategorySpec(
        "pen", "pen", "seen",
        ("tip", "grip", "body", "clip", "button"), ("tip", "grip", "body"),
        "long axis x, writing tip at +x, clip (if any) on the +z side",
        ((0.13, 0.15), (0.007, 0.015), (0.007, 0.017)), T.pen),
    CategorySpec(
        "phone", "phone", "seen",
        ("body", "screen", "button", "camera"), ("body", "screen", "button", "camera"),
        "long axis x (top edge +x), screen facing +z, camera on the back (-z)",
        ((0.13, 0.165), (0.063, 0.081), (0.0075, 0.014)), D.phone),
    CategorySpec(
        "power_drill", "power drill", "seen",
        ("body", "chuck", "bit", "handle", "trigger", "battery"),
        ("body", "chuck", "handle", "trigger", "battery"),
        "drilling axis +x (chuck, bit at +x), handle hanging towards -z, trigger on the "
        "handle's front (+x) side",
        ((0.15, 0.32), (0.05, 0.085), (0.14, 0.25)), T.power_drill),
    CategorySpec(
        "screwdriver", "screwdriver", "seen",
        ("handle", "shaft", "tip"), ("handle", "shaft", "tip"),
        "long axis x, tip at +x, handle at -x",
        ((0.13, 0.31), (0.02, 0.042), (0.02, 0.042)), T.screwdriver),
    CategorySpec(
        "teapot", "teapot", "seen",
        ("base", "body", "lid", "knob", "spout", "handle"),
        ("base", "body", "lid", "knob", "spout", "handle"),
        "axis +z, spout towards +x, handle towards -x, lid on top",
        ((0.2, 0.31), (0.105, 0.16), (0.09, 0.18)), C.teapot),
    # ------------------------------------------------------------------ unseen (8)
    CategorySpec(
        "bowl", "bowl", "unseen",
        ("base", "body", "rim", "interior"), ("base", "body", "rim", "interior"),
        "axis +z, opening up",
        ((0.12, 0.2), (0.12, 0.2), (0.027, 0.081)), C.bowl),
    CategorySpec(
        "cup", "cup", "unseen",
        ("base", "body", "rim", "interior", "handle"), ("base", "body", "rim", "interior"),
        "axis +z, opening up; a teacup's handle towards +x",
        ((0.065, 0.13), (0.065, 0.1), (0.055, 0.135)), C.cup),
    CategorySpec(
        "flashlight", "flashlight", "unseen",
        ("head", "lens", "body", "button", "tail"), ("head", "lens", "body", "button", "tail"),
        "long axis x, light (lens) at +x, tail at -x, side switch on +z",
        ((0.095, 0.27), (0.012, 0.07), (0.012, 0.07)), T.flashlight),
    CategorySpec(
        "game_controller", "game controller", "unseen",
        ("body", "grip", "button", "joystick", "trigger"),
        ("body", "grip", "button", "joystick", "trigger"),
        "face (buttons, sticks) up +z, width along x, grips towards -y (the player), "
        "shoulder triggers at +y",
        ((0.12, 0.17), (0.075, 0.115), (0.04, 0.065)), D.game_controller),
    CategorySpec(
        "headphones", "headphones", "unseen",
        ("headband", "slider", "earcup", "cushion"), ("headband", "slider", "earcup", "cushion"),
        "headband arching over +z in the xz-plane, ear cups at +-x with cushions facing the "
        "origin",
        ((0.16, 0.23), (0.06, 0.1), (0.16, 0.25)), D.headphones),
    CategorySpec(
        "knife", "knife", "unseen",
        ("blade", "handle", "bolster"), ("blade", "handle"),
        "long axis x, blade tip at +x, handle at -x, cutting edge down (-z), blade flat in "
        "the xz-plane",
        ((0.15, 0.37), (0.012, 0.021), (0.016, 0.055)), T.knife),
    CategorySpec(
        "trigger_sprayer", "trigger sprayer", "unseen",
        ("base", "body", "neck", "head", "trigger", "nozzle"),
        ("base", "body", "neck", "head", "trigger", "nozzle"),
        "axis +z, sprayer head on top, nozzle pointing +x, trigger under the head's front",
        ((0.08, 0.135), (0.04, 0.09), (0.19, 0.3)), C.trigger_sprayer),
    CategorySpec(
        "wineglass", "wineglass", "unseen",
        ("base", "stem", "bowl", "rim", "interior"), ("base", "stem", "bowl", "rim", "interior"),
        "axis +z, foot at -z, opening up",
        ((0.06, 0.1), (0.06, 0.1), (0.13, 0.23)), C.wineglass),
)

#: name -> spec, in the paper's order (seen first, then unseen)
CATEGORIES: dict[str, CategorySpec] = {spec.name: spec for spec in _TABLE}


def category_names(split: Split | None = None) -> list[str]:
    """Category names, all or one split's, in table order."""
    if split not in (None, "seen", "unseen"):
        raise ValueError(f"split must be 'seen', 'unseen' or None, got {split!r}")
    return [n for n, spec in CATEGORIES.items() if split is None or spec.split == split]


def get_category(name: str) -> CategorySpec:
    """The spec of ``name`` (case-insensitive; spaces, hyphens, underscores alike)."""
    key = normalize_name(name)
    try:
        return CATEGORIES[key]
    except KeyError:
        raise UnknownCategoryError(name, list(CATEGORIES)) from None


def generate(category: str, seed: int = 0) -> LabelledMesh:
    """Instance ``seed`` of ``category``: a watertight, part-labelled mesh in metres."""
    return get_category(category).generate(seed)


def generate_many(category: str, seeds: Iterable[int]) -> list[LabelledMesh]:
    spec = get_category(category)
    return [spec.generate(seed) for seed in seeds]
