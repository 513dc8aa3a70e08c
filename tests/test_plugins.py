"""The plugin system: entry points, duplicates, autoload switch, unknown names."""

from __future__ import annotations

import sys
import types
from importlib import metadata
from pathlib import Path

import pytest

import cmt_core
from cmt_core import HandSpec, SimulatorSpec, build_registry, hookimpl
from cmt_core.errors import PluginError, UnknownHandError, UnknownSimulatorError
from cmt_core.plugins import DISABLE_AUTOLOAD_ENV


def _hand_plugin(name: str, *hand_names: str):
    mod = types.ModuleType(name)

    @hookimpl
    def cmt_register_hands(register):
        for n in hand_names:
            register(HandSpec(name=n, loader=lambda device="cpu", **kw: None, summary=f"fake {n}"))

    mod.cmt_register_hands = cmt_register_hands
    return mod


class _FakeDist:
    """Just enough of importlib.metadata.Distribution for pluggy's entry-point loader."""

    def __init__(self, name, entry_points):
        self.metadata = {"name": name}
        self.entry_points = entry_points
        self.version = "9.9"
        self._normalized_name = name

    @property
    def name(self):
        return self.metadata["name"]


def test_registry_is_fresh_each_time():
    a = build_registry(autoload=False, builtins=False, plugins=[_hand_plugin("p1", "alpha")])
    b = build_registry(autoload=False, builtins=False)
    assert a.hand_names() == ["alpha"]
    assert b.hand_names() == []


def test_duplicate_hand_names_raise():
    with pytest.raises(PluginError, match="registered twice"):
        build_registry(autoload=False, builtins=False, plugins=[_hand_plugin("p1", "alpha"), _hand_plugin("p2", "alpha")])


def test_unknown_hand_lists_registered_ones():
    reg = build_registry(autoload=False, builtins=False, plugins=[_hand_plugin("p1", "alpha", "beta")])
    with pytest.raises(UnknownHandError) as err:
        reg.hand_spec("gamma")
    assert "alpha, beta" in str(err.value)
    with pytest.raises(UnknownSimulatorError):
        reg.simulator_spec("nope")


def test_misspelt_hook_is_an_error():
    mod = types.ModuleType("bad")

    @hookimpl
    def cmt_register_handz(register):  # typo
        pass

    mod.cmt_register_handz = cmt_register_handz
    with pytest.raises(PluginError, match="unknown hook"):
        build_registry(autoload=False, builtins=False, plugins=[mod])


def test_wrong_spec_type_is_an_error():
    mod = types.ModuleType("wrong")

    @hookimpl
    def cmt_register_hands(register):
        register({"name": "x"})

    mod.cmt_register_hands = cmt_register_hands
    with pytest.raises(PluginError, match="expected a HandSpec"):
        build_registry(autoload=False, builtins=False, plugins=[mod])


def test_invalid_names_are_rejected():
    with pytest.raises(ValueError):
        HandSpec(name="Bad Name", loader=lambda **kw: None)
    with pytest.raises(ValueError):
        SimulatorSpec(name="", loader=lambda **kw: None)


def test_entry_points_are_loaded_with_distribution(monkeypatch):
    plugin = _hand_plugin("fake_ep_plugin", "epsilon")
    monkeypatch.setitem(sys.modules, "fake_ep_plugin", plugin)
    ep = metadata.EntryPoint(name="fakehand", value="fake_ep_plugin", group="cmt")
    dist = _FakeDist("fake-dist", [ep])
    monkeypatch.setattr(metadata, "distributions", lambda **kw: iter([dist]))
    reg = build_registry(autoload=True, builtins=False)
    spec = reg.hand_spec("epsilon")
    assert spec.plugin == "fakehand"
    assert spec.distribution == "fake-dist 9.9"


def test_broken_entry_point_is_skipped_with_one_warning(monkeypatch):
    from cmt_core import plugins

    monkeypatch.setattr(plugins, "_WARNED", set())
    good = _hand_plugin("fine_hand_pkg", "finehand")
    monkeypatch.setitem(sys.modules, "fine_hand_pkg", good)
    eps = [metadata.EntryPoint(name="brokenhand", value="no_such_module_for_cmt", group="cmt")]
    dists = [_FakeDist("cmt-brokenhand", eps),
             _FakeDist("fine-dist", [metadata.EntryPoint(name="finehand", value="fine_hand_pkg", group="cmt")])]
    monkeypatch.setattr(metadata, "distributions", lambda **kw: iter(dists))
    with pytest.warns(plugins.PluginLoadWarning) as caught:
        reg = build_registry(autoload=True, builtins=False)
        build_registry(autoload=True, builtins=False)  # built again: no second warning
    assert len(caught) == 1
    text = str(caught[0].message)
    assert "'brokenhand'" in text and "cmt-brokenhand 9.9" in text and "No module named 'no_such_module_for_cmt'" in text
    # the plugin that loads still works; the broken one is listed, not registered
    assert reg.hand_names() == ["finehand"]
    assert [b.name for b in reg.broken] == ["brokenhand"]
    # asking for the broken plugin's hand (or simulator) fails with its load error ...
    with pytest.raises(PluginError, match="No module named 'no_such_module_for_cmt'"):
        reg.hand_spec("brokenhand")
    with pytest.raises(PluginError, match="failed to load"):
        reg.simulator_spec("brokenhand")
    # ... and an unknown name says which plugins failed, in case one of them provides it
    with pytest.raises(UnknownHandError, match="brokenhand \\(cmt-brokenhand 9.9\\)"):
        reg.hand_spec("otherhand")


def test_registration_errors_of_a_loaded_plugin_stay_errors_beside_a_broken_one(monkeypatch):
    from cmt_core import plugins

    monkeypatch.setattr(plugins, "_WARNED", set())
    monkeypatch.setitem(sys.modules, "dup_a", _hand_plugin("dup_a", "samehand"))
    monkeypatch.setitem(sys.modules, "dup_b", _hand_plugin("dup_b", "samehand"))
    dists = [_FakeDist("broken-dist", [metadata.EntryPoint(name="broken2", value="no_such_module_2", group="cmt")]),
             _FakeDist("a", [metadata.EntryPoint(name="dup_a", value="dup_a", group="cmt")]),
             _FakeDist("b", [metadata.EntryPoint(name="dup_b", value="dup_b", group="cmt")])]
    monkeypatch.setattr(metadata, "distributions", lambda **kw: iter(dists))
    with pytest.warns(plugins.PluginLoadWarning), pytest.raises(PluginError, match="registered twice"):
        build_registry(autoload=True, builtins=False)


def _broken_distribution(root):
    """An installed-looking distribution (a .dist-info folder on the path) whose entry point
    imports a module that imports a package that is not installed."""
    (root / "cmt_brokenhand").mkdir()
    (root / "cmt_brokenhand" / "__init__.py").write_text("import a_dependency_that_is_not_installed\n")
    info = root / "cmt_brokenhand-0.3.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: cmt-brokenhand\nVersion: 0.3\n")
    (info / "entry_points.txt").write_text("[cmt]\nbrokenhand = cmt_brokenhand\n")
    return root


def test_a_broken_installed_plugin_leaves_the_commands_working(tmp_path):
    """`cmt hands` and `cmt simulators` list it; a built-in hand still works; asking for its
    hand fails at once with the import error."""
    import os
    import subprocess

    root = _broken_distribution(tmp_path)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(root), os.environ.get("PYTHONPATH", "")]))
    run = lambda *a: subprocess.run([sys.executable, "-m", "cmt_core.cli", *a], capture_output=True, text=True,  # noqa: E731
                                    env=env, cwd=tmp_path, timeout=120)
    hands = run("hands")
    assert hands.returncode == 0, hands.stderr
    assert "brokenhand (broken)" in hands.stdout and "shadowhand" in hands.stdout
    assert "a_dependency_that_is_not_installed" in hands.stdout
    warnings_ = [line for line in hands.stderr.splitlines() if "brokenhand" in line]
    assert len(warnings_) == 1 and warnings_[0].startswith("cmt: warning: ") and "cmt-brokenhand 0.3" in warnings_[0]
    sims = run("simulators")
    assert sims.returncode == 0 and "brokenhand (broken)" in sims.stdout, sims.stderr
    template = Path(cmt_core.__file__).parent / "assets" / "templates" / "mug_hold_handle_shadowhand.json"
    maps = run("maps", "--grasps", str(template), "--out", str(tmp_path / "m.npz"), "--points", "256")
    assert maps.returncode == 0, maps.stderr
    asked = run("demo", "--hand", "brokenhand", "--out", str(tmp_path / "demo"))
    assert asked.returncode == 1
    assert "a_dependency_that_is_not_installed" in asked.stderr and "Traceback" not in asked.stderr
    assert not (tmp_path / "demo").exists()


def test_disable_autoload_env(monkeypatch):
    plugin = _hand_plugin("fake_ep_plugin2", "zeta")
    monkeypatch.setitem(sys.modules, "fake_ep_plugin2", plugin)
    ep = metadata.EntryPoint(name="zeta", value="fake_ep_plugin2", group="cmt")
    monkeypatch.setattr(metadata, "distributions", lambda **kw: iter([_FakeDist("z", [ep])]))
    monkeypatch.setenv(DISABLE_AUTOLOAD_ENV, "1")
    reg = build_registry()
    assert "zeta" not in reg.hand_names()
    # the built-in hands still register, by the same hooks, when autoload is off
    assert {"shadowhand", "inspire", "mano"} <= set(reg.hand_names())


def test_builtins_arrive_through_entry_points():
    reg = build_registry(autoload=True)
    for name in ("shadowhand", "inspire", "mano"):
        assert reg.hand_spec(name).distribution.startswith("cmt ")


def test_every_hook_is_documented():
    from cmt_core import hookspecs

    hooks = [n for n in dir(hookspecs) if n.startswith("cmt_")]
    assert hooks, "no hooks found"
    readme = (cmt_core.__file__ and __import__("pathlib").Path(cmt_core.__file__).resolve().parents[1] / "README.md").read_text()
    for name in hooks:
        assert getattr(hookspecs, name).__doc__, f"{name} has no docstring"
        assert name in readme, f"{name} is not documented in the README"


def test_registration_is_cheap():
    """Registering the built-in hands imports no URDF parser and builds no hand."""
    import subprocess

    code = (
        "import sys; from cmt_core import build_registry; r = build_registry(); "
        "assert {'shadowhand','inspire','mano'} <= set(r.hand_names()); "
        "print('pytorch_kinematics' in sys.modules, 'sapien' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["False", "False"]


def _simulator_plugin(name: str, *specs: tuple[str, int, str]):
    """A plugin registering simulators ``(name, priority, why_unavailable or "")``."""
    mod = types.ModuleType(name)

    @hookimpl
    def cmt_register_simulators(register):
        for n, priority, why in specs:
            register(SimulatorSpec(name=n, loader=lambda **kw: None, priority=priority,
                                   available=lambda why=why: (not why, why)))

    mod.cmt_register_simulators = cmt_register_simulators
    return mod


def test_choose_simulator_falls_back_with_a_note():
    from cmt_core.errors import CmtError

    reg = build_registry(autoload=False, builtins=False, plugins=[
        _simulator_plugin("sims", ("physics", 10, "physics engine not installed"), ("geometric", 1, ""))])
    spec, note = reg.choose_simulator()
    assert spec.name == "geometric"
    assert "'physics' (priority 10): physics engine not installed" in note
    assert reg.choose_simulator("geometric") == (reg.simulator_spec("geometric"), "")
    with pytest.raises(CmtError, match="'physics' is not available: physics engine not installed"):
        reg.choose_simulator("physics")
    with pytest.raises(UnknownSimulatorError):
        reg.choose_simulator("nonexistent")


def test_choose_simulator_prefers_the_highest_available_priority():
    reg = build_registry(autoload=False, builtins=False, plugins=[
        _simulator_plugin("sims", ("physics", 10, ""), ("geometric", 1, ""))])
    assert reg.choose_simulator() == (reg.simulator_spec("physics"), "")


def test_choose_simulator_without_simulators_says_why():
    from cmt_core.errors import CmtError

    reg = build_registry(autoload=False, builtins=False)
    with pytest.raises(CmtError, match="no simulator is registered"):
        reg.choose_simulator()


def _entry_point_to(monkeypatch, module_name: str, module, dist_name: str = "my-hand-dist"):
    monkeypatch.setitem(sys.modules, module_name, module)
    ep = metadata.EntryPoint(name="myhand", value=module_name, group="cmt")
    monkeypatch.setattr(metadata, "distributions", lambda **kw: iter([_FakeDist(dist_name, [ep])]))


def test_entry_point_registering_nothing_names_entry_point_file_and_distribution(monkeypatch, tmp_path):
    mod = types.ModuleType("my_hand_pkg")
    mod.__file__ = str(tmp_path / "my_hand_pkg" / "__init__.py")

    @hookimpl
    def cmt_register_hands(register):
        pass  # registers no hand

    mod.cmt_register_hands = cmt_register_hands
    _entry_point_to(monkeypatch, "my_hand_pkg", mod)
    with pytest.raises(PluginError) as err:
        build_registry(autoload=True, builtins=False)
    message = str(err.value)
    assert "'myhand'" in message and "my-hand-dist 9.9" in message
    assert mod.__file__ in message and "registers no hands" in message
    assert "\n" not in message


def test_shadowing_folder_without_hooks_is_an_error(monkeypatch, tmp_path):
    """A bare folder named like the package resolves to a namespace package with no hooks."""
    folder = tmp_path / "my_hand_pkg"
    folder.mkdir()
    mod = types.ModuleType("my_hand_pkg")
    mod.__file__ = None
    mod.__path__ = [str(folder)]
    _entry_point_to(monkeypatch, "my_hand_pkg", mod)
    with pytest.raises(PluginError, match="shadows it") as err:
        build_registry(autoload=True, builtins=False)
    assert str(folder) in str(err.value) and "without __init__.py" in str(err.value)


def test_entry_point_registering_a_hand_passes(monkeypatch):
    _entry_point_to(monkeypatch, "good_hand_pkg", _hand_plugin("good_hand_pkg", "goodhand"))
    assert build_registry(autoload=True, builtins=False).hand_names() == ["goodhand"]
