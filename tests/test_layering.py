"""Layering of the installed package, read from the source with ``ast`` (nothing is imported).

The library under ``cmt_core/`` never imports its command line (``cmt_core.cli``); the command
line calls the library. Test and maintainer helpers stay out of the library modules.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import cmt_core

PACKAGE_DIR = Path(cmt_core.__file__).resolve().parent
PACKAGE = "cmt_core"


def module_name(path: Path, root: Path = PACKAGE_DIR, package: str = PACKAGE) -> str:
    """Dotted name of the module in ``path`` (a package's ``__init__.py`` names the package)."""
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join([package, *parts])


def imported_modules(source: str, name: str, is_package: bool) -> set[str]:
    """Absolute names of the modules that ``source`` (module ``name``) imports, anywhere in it.

    ``from X import y`` counts as importing ``X`` and ``X.y`` (``y`` may be a submodule).
    """
    out: set[str] = set()
    base = name.split(".") if is_package else name.split(".")[:-1]
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            out.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                up = base[: len(base) - (node.level - 1)] if node.level > 1 else base
                target = ".".join([*up, node.module] if node.module else up)
            else:
                target = node.module or ""
            out.add(target)
            out.update(f"{target}.{alias.name}" for alias in node.names)
    return out


def library_files() -> list[Path]:
    """Every ``.py`` file of the package outside ``cmt_core/cli/``."""
    cli = PACKAGE_DIR / "cli"
    return sorted(p for p in PACKAGE_DIR.rglob("*.py") if cli not in p.parents)


def _imports_of(path: Path) -> set[str]:
    return imported_modules(path.read_text(encoding="utf-8"), module_name(path), path.name == "__init__.py")


def _is_within(module: str, package: str) -> bool:
    return module == package or module.startswith(package + ".")


def test_scanner_resolves_relative_imports():
    """The scanner sees a CLI import however it is spelt (else the layering test proves nothing)."""
    src = "from ..cli import main\nfrom ..cli.simulators import describe\nimport cmt_core.cli.hands\n"
    got = imported_modules(src, "cmt_core.transfer.assets", is_package=False)
    assert {"cmt_core.cli", "cmt_core.cli.main", "cmt_core.cli.simulators", "cmt_core.cli.hands"} <= got
    inside_fn = "def f():\n    from .. import cli\n"
    assert "cmt_core.cli" in imported_modules(inside_fn, "cmt_core.bench.runner", is_package=False)
    pkg = "from .simulators import describe\n"
    assert "cmt_core.cli.simulators" in imported_modules(pkg, "cmt_core.cli", is_package=True)
    assert "cmt_core.sim.base" in imported_modules("from .base import X\n", "cmt_core.sim", is_package=True)
    assert "cmt_core.base" in imported_modules("from .base import X\n", "cmt_core.sim", is_package=False)


def test_library_files_are_found():
    files = library_files()
    names = {module_name(p) for p in files}
    assert {"cmt_core.plugins", "cmt_core.transfer.pipeline", "cmt_core.bench.runner"} <= names
    assert not any(_is_within(n, "cmt_core.cli") for n in names)


@pytest.mark.parametrize("path", library_files(), ids=lambda p: module_name(p))
def test_library_does_not_import_its_cli(path):
    """Nothing under cmt_core/ outside cmt_core/cli/ imports cmt_core.cli (at any depth)."""
    cli = sorted(m for m in _imports_of(path) if _is_within(m, "cmt_core.cli"))
    assert not cli, f"{path.relative_to(PACKAGE_DIR.parent)} imports {cli}; move the shared code into the library"


def test_library_does_not_import_the_test_helpers():
    """Only ``cmt_core.testing`` itself uses the test helpers; library modules never do."""
    offenders = {
        module_name(p): sorted(m for m in _imports_of(p) if _is_within(m, "cmt_core.testing"))
        for p in library_files()
        if not _is_within(module_name(p), "cmt_core.testing")
    }
    offenders = {k: v for k, v in offenders.items() if v}
    assert not offenders, offenders
