"""``cmt hands new``: an installable hand plugin package written from a URDF.

Layout of ``OUT`` for hand ``NAME`` (module ``cmt_NAME``)::

    OUT/pyproject.toml              entry point ``cmt`` -> cmt_NAME, package data
    OUT/cmt_NAME/__init__.py        the cmt_register_hands hook and the lazy loader
    OUT/cmt_NAME/NAME.urdf          the URDF, mesh paths made relative to it; collision
                                    meshes of mapped links replaced by fitted primitives, or
                                    by the mesh's convex pieces where primitives stay over the
                                    tolerance (meshes/convex/*.obj)
    OUT/cmt_NAME/NAME.toml          the guessed description (:mod:`cmt_core.hands.guess`)
    OUT/cmt_NAME/meshes/...         every mesh the URDF names
    OUT/tests/test_NAME_contract.py cmt's hand contract for the new hand
"""

from __future__ import annotations

import shutil
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

from ..errors import DescriptionError
from .description import parse_urdf, resolve_mesh_path
from .fit import FIT_TOLERANCE, MAX_PIECES, fit_link_meshes, write_fitted_urdf
from .guess import HandGuess, find_palm, guess_hand

_INIT = '''"""cmt hand plugin: {name} (written by `cmt hands new` from {source}).

Installing this package adds the hand ``{name}`` to ``cmt hands``; cmt finds it through the
``cmt`` entry point in pyproject.toml. The description ({name}.toml) was guessed from the
URDF's kinematic tree: check it with ``cmt hands show {name} --picture {name}.png``.
"""

from __future__ import annotations

from pathlib import Path

from cmt_core import HandSpec, hookimpl

DESCRIPTION = Path(__file__).resolve().with_name("{name}.toml")


def load(device: str = "cpu", surface_points: int | None = None, **_ignored):
    """Build the hand's HandModel (parses the URDF; called lazily by cmt)."""
    from cmt_core.hands.urdf_hand import URDFHand

    return URDFHand(DESCRIPTION, device=device, surface_points=surface_points)


@hookimpl
def cmt_register_hands(register):
    register(HandSpec(name="{name}", loader=load, summary="{summary}", backend="urdf"))
'''

_PYPROJECT = '''[build-system]
requires = ["setuptools>=64"]
build-backend = "setuptools.build_meta"

[project]
name = "cmt-{dist}"
version = "0.1.0"
description = "cmt hand plugin: {name}"
requires-python = ">=3.10"
dependencies = ["cmt"]

[project.entry-points.cmt]
{name} = "{module}"

[tool.setuptools]
packages = ["{module}"]

# the description, the URDF and its meshes must ship with the package
[tool.setuptools.package-data]
{module} = ["*.toml", "*.urdf", "meshes/**/*"]
'''

_TEST = '''"""The {name} hand passes cmt's hand contract, exactly as a built-in hand does."""

from cmt_core.testing import HandContractTests


class Test{cls}(HandContractTests):
    hand_name = "{name}"
'''


@dataclass
class NewPackage:
    """What :func:`write_plugin_package` wrote."""

    root: Path
    module: str
    package_dir: Path
    description: Path
    urdf: Path
    guess: HandGuess
    fitted: dict


def _copy_meshes(urdf: Path, tree: ET.ElementTree, package_dir: Path) -> int:
    """Copy every mesh the URDF names into package_dir/meshes and point the URDF at it."""
    copied = {}
    for mesh in tree.getroot().iter("mesh"):
        fn = mesh.get("filename", "")
        src = resolve_mesh_path(urdf, fn)
        if src is None:
            raise DescriptionError(f"{urdf.name}: mesh {fn!r} not found; put it where the URDF names it (relative to the URDF)")
        if src not in copied:
            try:
                rel = src.relative_to(urdf.parent.resolve())
            except ValueError:
                rel = Path(src.name)
            if rel.parts and rel.parts[0] == "meshes":
                rel = Path(*rel.parts[1:])
            dest = package_dir / "meshes" / rel
            dest.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(src, dest)
            copied[src] = (Path("meshes") / rel).as_posix()
        mesh.set("filename", copied[src])
    return len(copied)


def beyond_tolerance(worst_mm: float, pieces: int) -> str:
    """A note for a fit further from its mesh than :data:`~cmt_core.hands.fit.FIT_TOLERANCE`
    at worst (empty otherwise): boxes, spheres, cylinders and capsules do not follow a large
    rounded piece closely. The simulators collide with the same primitives, so the model and
    the simulation agree with each other; both differ from the mesh by this much."""
    if round(worst_mm, 1) <= FIT_TOLERANCE * 1000:
        return ""
    return (f"; more than the {FIT_TOLERANCE * 1000:.0f} mm aimed for ({pieces} primitives came closest of the "
            f"unions of up to {MAX_PIECES} tried, and of the mesh's convex pieces)")


def write_plugin_package(urdf: str | Path, name: str, out: str | Path, *, left: bool = False,
                         surface_points: int = 1024) -> NewPackage:
    """Write the plugin package for the hand in ``urdf`` into ``out`` (see the module docstring)."""
    from ..specs import HandSpec

    urdf = Path(urdf).resolve()
    if not urdf.is_file():
        raise DescriptionError(f"URDF {urdf} does not exist; give the path of the hand's .urdf file")
    try:
        HandSpec(name=name, loader=lambda **kw: None)
    except ValueError as exc:
        raise DescriptionError(str(exc)) from exc
    out = Path(out)
    module = "cmt_" + name.replace("-", "_")
    package_dir = out / module
    if package_dir.exists() and any(package_dir.iterdir()):
        raise DescriptionError(f"{package_dir} already exists and is not empty; choose another --out or remove it")
    created = not out.exists()
    package_dir.mkdir(parents=True, exist_ok=True)
    try:
        return _write(urdf, name, out, module, package_dir, left=left, surface_points=surface_points)
    except BaseException:
        shutil.rmtree(out if created else package_dir, ignore_errors=True)  # no half-written package
        raise


def _write(urdf: Path, name: str, out: Path, module: str, package_dir: Path, *, left: bool,
           surface_points: int) -> NewPackage:
    # the URDF with meshes copied beside it
    tree = ET.parse(str(urdf))
    n_meshes = _copy_meshes(urdf, tree, package_dir)
    copied = package_dir / f"{name}.urdf"
    tree.write(str(copied), encoding="utf-8", xml_declaration=True)

    # primitives fitted to the collision meshes of the palm and every link below it, written
    # into the copied URDF, so that simulators and cmt's model collide with the same geometry
    facts = parse_urdf(copied)
    palm, above, _, _ = find_palm(facts, urdf.name)
    fits = fit_link_meshes(facts, links=[l for l in facts.links if l not in above], convex=True)
    if fits:
        write_fitted_urdf(copied, fits, copied)
    fitted = {l: {"kind": f.kind, "pieces": len(f.primitives), "mesh": ", ".join(f.meshes), "worst_mm": f.worst_mm, "mean_mm": f.mean_mm}
              for l, f in fits.items()}
    guess = guess_hand(copied, name, left=left, surface_points=surface_points, fitted=fitted)
    guess.reasons += [f"fitted (written into the URDF): {f.summary()}{beyond_tolerance(f.worst_mm, len(f.primitives))}"
                      for f in fits.values()]
    kept = parse_urdf(copied).mesh_links()
    if kept:
        guess.reasons.append(f"mesh collisions kept above the palm {palm!r} (simulators collide with them, cmt's "
                             f"model does not): {kept}")
    guess.reasons.insert(0, f"source: {urdf} ({n_meshes} mesh files copied)")
    description = package_dir / f"{name}.toml"
    description.write_text(guess.to_toml(copied.name))
    summary = f"{name} (from {urdf.name}, {len(guess.fingers)} fingers, description guessed by cmt hands new)"
    (package_dir / "__init__.py").write_text(_INIT.format(name=name, source=urdf.name, summary=summary))
    (out / "pyproject.toml").write_text(_PYPROJECT.format(name=name, dist=name.replace("_", "-"), module=module))
    (out / "tests").mkdir(exist_ok=True)
    cls = "".join(w.capitalize() for w in name.replace("-", "_").split("_"))
    (out / "tests" / f"test_{name.replace('-', '_')}_contract.py").write_text(_TEST.format(name=name, cls=cls))
    return NewPackage(out, module, package_dir, description, copied, guess, fitted)
