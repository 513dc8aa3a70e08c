"""Exceptions raised by cmt.

Every error says what went wrong and what to do about it. All derive from
:class:`CmtError`, so a caller can catch the whole family at once.
"""

from __future__ import annotations


class CmtError(Exception):
    """Base class of every error cmt raises on purpose."""


class PluginError(CmtError):
    """A plugin misbehaved: duplicate names, bad specs, unknown hooks."""


class UnknownHandError(CmtError, KeyError):
    """A hand name that no registered plugin provides."""

    def __init__(self, name: str, registered: list[str], note: str = ""):
        self.name = name
        self.registered = sorted(registered)
        listed = ", ".join(self.registered) or "(none)"
        super().__init__(
            f"unknown hand {name!r}; registered hands: {listed}. "
            "Install the plugin that provides it or check `cmt hands`." + (f" ({note})" if note else "")
        )

    def __str__(self) -> str:  # KeyError would otherwise quote the message
        return self.args[0]


class UnknownSimulatorError(CmtError, KeyError):
    """A simulator name that no registered plugin provides."""

    def __init__(self, name: str, registered: list[str], note: str = ""):
        self.name = name
        self.registered = sorted(registered)
        listed = ", ".join(self.registered) or "(none)"
        super().__init__(
            f"unknown simulator {name!r}; registered simulators: {listed}. "
            "See `cmt simulators`." + (f" ({note})" if note else "")
        )

    def __str__(self) -> str:
        return self.args[0]


class DescriptionError(CmtError):
    """A hand description file is malformed (unknown link, bad part id, missing URDF...)."""


class MeshError(CmtError):
    """An object mesh or point cloud cannot be used (empty, NaN, wrong units...)."""


class OutputError(CmtError):
    """An output file or folder cannot be written (checked before any work is done)."""


class GraspFileError(CmtError):
    """A grasp file is malformed or does not match its hand."""


class JointLimitError(GraspFileError):
    """Joint values outside the hand's limits."""


class CheckpointError(CmtError):
    """A model checkpoint is missing, corrupt, or does not match the configuration."""


class SynthesisError(CmtError):
    """Grasps cannot be synthesised as asked: no usable contact points, a task region the
    hand cannot reach, parts the object lacks."""


class DatasetError(CmtError):
    """A dataset build cannot proceed: bad profile, shard, output folder or input meshes."""


class MissingDependencyError(CmtError, ImportError):
    """An optional dependency is not installed; the message names the extra to install."""

    def __init__(self, package: str, extra: str, purpose: str = ""):
        self.package = package
        self.extra = extra
        why = f" (needed for {purpose})" if purpose else ""
        super().__init__(
            f"the optional package {package!r} is not installed{why}; "
            f"install it with: pip install 'cmt[{extra}]'"
        )


def require(module: str, extra: str, purpose: str = ""):
    """Import ``module`` or raise :class:`MissingDependencyError` naming ``extra``."""
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError as exc:  # pragma: no cover - exercised by tests with monkeypatch
        raise MissingDependencyError(module, extra, purpose) from exc
