"""Versions and machine of a benchmark run, for its report."""

from __future__ import annotations

import os
import platform

import numpy as np
import torch


def environment() -> dict:
    """Versions and machine, for the report."""
    from .. import __version__

    env = {"cmt": __version__, "python": platform.python_version(), "torch": torch.__version__, "numpy": np.__version__}
    for mod in ("sapien", "trimesh", "scipy"):
        try:
            env[mod] = __import__(mod).__version__
        except Exception:
            env[mod] = "not installed"
    env["platform"] = platform.platform()
    env["machine"] = platform.machine()
    env["processor"] = platform.processor() or "unknown"
    env["cpu_count"] = os.cpu_count()
    try:
        env["cpu_affinity"] = len(os.sched_getaffinity(0))
    except AttributeError:
        pass
    env["torch_threads"] = torch.get_num_threads()
    env["omp_num_threads"] = os.environ.get("OMP_NUM_THREADS")
    env["cuda"] = torch.cuda.get_device_name(0) if torch.cuda.is_available() else None
    return env
