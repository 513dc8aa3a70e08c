"""Shared test fixtures: the reference data folder and per-worker thread limits."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
import torch

REPO = Path(__file__).resolve().parents[1]
REFERENCE = REPO.parent / "shared" / "reference"

if os.environ.get("PYTEST_XDIST_WORKER"):
    # two xdist workers on two cores: one thread each avoids oversubscription
    torch.set_num_threads(1)


@pytest.fixture(scope="session")
def reference_dir() -> Path:
    """../shared/reference, or skip the test when it is absent."""
    if not REFERENCE.is_dir():
        pytest.skip("../shared/reference is not present")
    return REFERENCE


def ycb_mesh_path(name: str) -> Path:
    path = REFERENCE / "objects" / "ycb" / name / "nontextured.stl"
    if not path.is_file():
        pytest.skip(f"reference object {name} is not present")
    return path


@pytest.fixture
def one_thread():
    """One intra-op thread for a test of tiny tensors (no oversubscription of the cores)."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)
