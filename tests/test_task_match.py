"""Task texts: a catalogue text passes quietly, any other text is reported with the known
task it is closest to, and texts that are no task fall below the threshold."""

from __future__ import annotations

import warnings

import pytest
import torch

from cmt_core.transfer.task_match import (
    MIN_SIMILARITY,
    TaskMatcher,
    TaskReadAsWarning,
    UnknownTaskWarning,
)


class _Encoder:
    """Fixed embeddings by text (unit vectors at chosen angles to the first known text)."""

    def __init__(self, table):
        self.table = table

    def encode(self, texts):
        return torch.tensor([self.table[t] for t in texts], dtype=torch.float32)


def test_every_text_but_a_catalogue_one_is_reported():
    enc = _Encoder({"hold the mug by its handle": [1.0, 0.0], "pour from the teapot": [0.0, 1.0],
                    "grab the mug handle": [0.9, 0.436], "juggle the mug": [0.7, -0.714]})
    m = TaskMatcher(enc, ["hold the mug by its handle", "pour from the teapot"], threshold=0.75)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a catalogue text, any case and punctuation: no warning
        assert m.check("Hold the mug by its handle.").exact
    with pytest.warns(TaskReadAsWarning) as near:
        got = m.check("grab the mug handle")
    assert got.known and not got.exact and got.closest == "hold the mug by its handle"
    text = " ".join(str(w.message) for w in near if w.category is TaskReadAsWarning)
    assert "'hold the mug by its handle'" in text and "0.90" in text, text
    with pytest.warns(UnknownTaskWarning, match="resembles none") as far:
        got = m.check("juggle the mug")
    assert not got.known and "0.70 < 0.75" in " ".join(str(w.message) for w in far)
    assert got.to_dict()["similarity"] == pytest.approx(0.7, abs=1e-3)


@pytest.fixture(scope="module")
def shipped_matcher():
    from cmt_core.diffusion.checkpoint import load_checkpoint
    from cmt_core.transfer.model_store import SHIPPED_CHECKPOINT

    model = load_checkpoint(SHIPPED_CHECKPOINT).model
    if not model.config.ablation.use_text:
        pytest.skip("the shipped model ignores the text")
    return TaskMatcher(model.text_encoder)


@pytest.mark.parametrize("text", ["juggle the mug on one finger", "throw the hammer across the room",
                                  "the weather is nice today", "asdf qwerty zxcv"])
def test_texts_that_are_no_task_fall_below_the_threshold(shipped_matcher, text):
    m = shipped_matcher.match(text)
    assert not m.known and m.similarity < MIN_SIMILARITY


@pytest.mark.parametrize("text,task", [("grab the mug by the handle", "mug/hold_handle"),
                                       ("hold the coffee mug using its handle", "mug/hold_handle"),
                                       ("twist open the bottle cap", "bottle/open_cap")])
def test_new_wordings_of_known_tasks_pass_it(shipped_matcher, text, task):
    from cmt_core.data.tasks import all_tasks

    m = shipped_matcher.match(text)
    assert m.known and not m.exact
    assert m.closest in next(t for t in all_tasks() if t.key == task).texts
