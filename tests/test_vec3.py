"""cmt_core.vec3: its reductions equal torch's, and the benchmark behind its figures runs."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
from repo_scripts import load_script

from cmt_core.vec3 import dot3, norm3, sum3

ROOT = Path(__file__).resolve().parents[1]


def test_reductions_equal_torchs():
    torch.manual_seed(0)
    a, b = torch.randn(4, 7, 3, dtype=torch.float64), torch.randn(4, 7, 3, dtype=torch.float64)
    assert torch.allclose(sum3(a), a.sum(-1))
    assert torch.allclose(dot3(a, b), (a * b).sum(-1))
    assert torch.allclose(norm3(a), torch.linalg.vector_norm(a, dim=-1))
    assert dot3(a, b).shape == (4, 7) and norm3(torch.zeros(2, 3)).eq(0).all()


def _bench():
    return load_script("benchmarks/bench_vec3.py")


def test_benchmark_prints_a_row_per_reduction(capsys):
    assert _bench().main(["--shape", "2", "8", "3", "--threads", "1"]) == 0
    rows = [line.split() for line in capsys.readouterr().out.splitlines()[2:]]
    assert len(rows) == 4 and all(r[0] == "1" and float(r[-1]) > 0 for r in rows)
    assert "bench_vec3.py" in (ROOT / "docs" / "performance.md").read_text(encoding="utf-8")


def test_benchmark_refuses_a_last_axis_other_than_three():
    with pytest.raises(SystemExit):
        _bench().main(["--shape", "8", "4"])
