"""Errors of grasp synthesis and dataset building, re-exported from :mod:`cmt_core.errors`."""

from __future__ import annotations

from ..errors import DatasetError, SynthesisError

__all__ = ["DatasetError", "SynthesisError"]
