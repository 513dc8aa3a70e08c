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


# ----------------------------------------------------------------------------- the import graph
def module_dependencies(source: str, name: str, is_package: bool, modules: set[str]) -> set[str]:
    """The modules among ``modules`` that ``source`` (module ``name``) imports, at module level
    or inside functions (every import statement counts, wherever it stands).

    ``from P import y`` depends on ``P.y`` when that is a module, else on ``P``; the parent
    packages that Python imports first are not counted (a module never imports *before* its
    package), so ``from . import sibling`` is an edge to the sibling only.
    """
    base = name.split(".") if is_package else name.split(".")[:-1]
    out: set[str] = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            out.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                up = base[: len(base) - (node.level - 1)]
                target = ".".join([*up, node.module] if node.module else up)
            else:
                target = node.module or ""
            for alias in node.names:
                sub = f"{target}.{alias.name}"
                out.add(sub if sub in modules else target)
    return {m for m in out if m in modules and m != name}


def package_files() -> list[Path]:
    """Every ``.py`` file of the package, the command line included."""
    return sorted(PACKAGE_DIR.rglob("*.py"))


def import_graph() -> dict[str, set[str]]:
    """Module → the package modules it imports (see :func:`module_dependencies`)."""
    files = {module_name(p): p for p in package_files()}
    names = set(files)
    return {
        m: module_dependencies(p.read_text(encoding="utf-8"), m, p.name == "__init__.py", names)
        for m, p in files.items()
    }


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of ``graph`` as ``[a, b, ..., a]``, or None (iterative depth-first search)."""
    state: dict[str, int] = {}  # 1: on the current path, 2: finished
    for root in sorted(graph):
        if root in state:
            continue
        path = [root]
        stack = [iter(sorted(graph[root]))]
        state[root] = 1
        while stack:
            nxt = next(stack[-1], None)
            if nxt is None:
                state[path.pop()] = 2
                stack.pop()
            elif state.get(nxt) == 1:
                return path[path.index(nxt):] + [nxt]
            elif nxt not in state:
                state[nxt] = 1
                path.append(nxt)
                stack.append(iter(sorted(graph.get(nxt, ()))))
    return None


def test_dependency_scanner_counts_what_runs():
    mods = {"cmt_core.bench", "cmt_core.bench.report", "cmt_core.bench.runner", "cmt_core.bench.tables", "cmt_core.io"}
    src = "from . import tables as T\nfrom ..io import atomic_write_json\ndef f():\n    from .runner import merge\n"
    got = module_dependencies(src, "cmt_core.bench.report", False, mods)
    assert got == {"cmt_core.bench.tables", "cmt_core.io", "cmt_core.bench.runner"}
    assert module_dependencies("from .runner import merge\n", "cmt_core.bench", True, mods) == {"cmt_core.bench.runner"}


def test_cycle_finder_finds_cycles():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": set()}) is None
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"a"}}) == ["a", "a"]


def test_import_graph_has_no_cycle():
    """No chain of imports, module-level or inside functions, leads from a cmt_core module
    back to itself."""
    graph = import_graph()
    assert {"cmt_core.bench.runner", "cmt_core.bench.report", "cmt_core.io"} <= set(graph)
    cycle = find_cycle(graph)
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


def folder_graph(graph: dict[str, set[str]]) -> dict[str, set[str]]:
    """The import graph between the package's folders (``cmt_core.data``, ``cmt_core.synthesis``,
    ...; a module at the top level is a node of its own)."""
    def folder(m: str) -> str:
        return ".".join(m.split(".")[:2])

    out: dict[str, set[str]] = {}
    for m, deps in graph.items():
        out.setdefault(folder(m), set()).update(folder(d) for d in deps if folder(d) != folder(m))
    return out


def test_folder_graph_has_no_cycle():
    """No folder imports, through any chain and lazy imports included, a folder that imports it."""
    graph = folder_graph(import_graph())
    assert {"cmt_core.data", "cmt_core.synthesis", "cmt_core.diffusion", "cmt_core.file_kinds"} <= set(graph)
    cycle = find_cycle(graph)
    assert cycle is None, "folder-level import loop: " + " -> ".join(cycle)


def private_imports(source: str) -> list[str]:
    """Names starting with one underscore that ``source`` imports from another module."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.ImportFrom) and node.module != "__future__":
            found += [a.name for a in node.names if a.name.startswith("_") and not a.name.startswith("__")]
    return found


def test_private_import_finder():
    assert private_imports("from .data import _PairSource, collate\nimport os\n") == ["_PairSource"]
    assert private_imports("from __future__ import annotations\nfrom . import __version__\n") == []


def test_no_private_name_is_imported_across_modules():
    """What a module shares is a public name; its underscored names stay its own."""
    plugins = PACKAGE_DIR.parent / "plugins"
    files = package_files() + (sorted(plugins.rglob("*.py")) if plugins.is_dir() else [])
    offenders = {str(p): names for p in files if (names := private_imports(p.read_text(encoding="utf-8")))}
    assert not offenders, offenders


MAX_MODULE_LINES = 600


def test_no_module_is_over_600_lines():
    """One module, one job: none of the package's modules is longer than 600 lines."""
    long = {}
    for p in package_files():
        with open(p, "rb") as fh:
            n = sum(1 for _ in fh)
        if n > MAX_MODULE_LINES:
            long[str(p.relative_to(PACKAGE_DIR.parent))] = n
    assert not long, f"modules over {MAX_MODULE_LINES} lines (split them by responsibility): {long}"
