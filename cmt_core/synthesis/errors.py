"""Errors of grasp synthesis and dataset building (both derive from :class:`CmtError`).

They live here until :mod:`cmt_core.errors` gains them (the proposed change moves these two
classes there unchanged and re-exports them from this module).
"""

from __future__ import annotations

from ..errors import CmtError


class SynthesisError(CmtError):
    """Grasps cannot be synthesised as asked: no usable contact points, a task region the
    hand cannot reach, parts the object lacks."""


class DatasetError(CmtError):
    """A dataset build cannot proceed: bad profile, shard, output folder or input meshes."""
