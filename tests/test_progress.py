"""Progress on long stages: shown on a terminal, silent in logs and with progress off."""

from __future__ import annotations

import io
import sys

import torch

from cmt_core.diffusion import CascadedTransferModel, ModelConfig
from cmt_core.progress import note, progress_bar


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def _sample(model, progress: bool):
    n = 64
    g = torch.Generator().manual_seed(0)
    pts = torch.rand(1, n, 3, generator=g) * 0.1
    return model.sample(pts, torch.rand(1, n, generator=g), torch.zeros(1, n, dtype=torch.long),
                        torch.nn.functional.normalize(torch.randn(1, n, 3, generator=g), dim=-1), pts,
                        texts=["pick it up"], steps=3, generator=g, progress=progress)


def test_sampling_shows_a_bar_on_a_terminal_only(monkeypatch):
    torch.manual_seed(0)
    model = CascadedTransferModel(ModelConfig.tiny())
    term = Terminal()
    monkeypatch.setattr(sys, "stderr", term)
    with_bar = _sample(model, progress=True)
    shown = term.getvalue()
    assert "sample maps" in shown and "/9 " in shown  # 3 stages x 3 DDIM steps
    term.truncate(0)
    term.seek(0)
    without = _sample(model, progress=False)
    assert term.getvalue() == ""
    assert torch.equal(with_bar["contact"], without["contact"])  # the bar changes nothing


def test_bars_and_notes_are_silent_off_a_terminal(monkeypatch):
    log = io.StringIO()  # not a terminal, e.g. a log file
    monkeypatch.setattr(sys, "stderr", log)
    with progress_bar(5, "work") as bar:
        bar.update(5)
    note("decomposing")
    assert log.getvalue() == ""
    term = Terminal()
    monkeypatch.setattr(sys, "stderr", term)
    note("decomposing")
    note("hidden", enabled=False)
    assert term.getvalue() == "decomposing\n"
