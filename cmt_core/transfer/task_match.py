"""Does the model know a task? Compare a task text with the texts it was trained on.

The model was trained on the task catalogue (:mod:`cmt_core.data.tasks`, each task in
several wordings) plus one task-free text per category ("grasp the mug"). The model embeds
whatever text it is given, so a text that is not one of those still runs; what changes is
how much the maps can follow it. Every such text is reported: with the closest known text
and its similarity (:class:`TaskReadAsWarning`) when the similarity reaches
:data:`MIN_SIMILARITY`, as unknown (:class:`UnknownTaskWarning`) below it. Only a
catalogue text itself (any case and punctuation) passes without a word.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import torch

#: cosine similarity (the shipped model's MiniLM text embeddings) from which a text counts as
#: a wording of a known task. ``benchmarks/task_similarity.py`` measures where it falls: a
#: catalogue wording left out and matched against the rest, new wordings of known tasks, and
#: texts that are no task at all but name a catalogue object ("juggle the mug on one finger")
#: (the figures are in docs/tasks.md)
MIN_SIMILARITY = 0.75


class TaskReadAsWarning(UserWarning):
    """The task text is not in the catalogue; the model reads it near a known task."""


class UnknownTaskWarning(UserWarning):
    """The task text resembles none of the tasks the model was trained on."""


@dataclass(frozen=True)
class TaskMatch:
    text: str  #: the query
    closest: str  #: the closest known text
    similarity: float  #: cosine similarity of their embeddings (1.0 for an exact match)
    known: bool  #: similarity >= the threshold
    exact: bool = False  #: the text is a catalogue text (any case and punctuation)

    def to_dict(self) -> dict:
        return {"text": self.text, "closest": self.closest, "similarity": round(self.similarity, 4), "known": self.known,
                "exact": self.exact}


def known_task_texts(extra: list[str] | None = None) -> list[str]:
    """Every text of the task catalogue, the task-free texts, then ``extra``."""
    from ..data.categories import category_names
    from ..data.tasks import all_tasks

    texts = [x for t in all_tasks() for x in t.texts]
    texts += [f"grasp the {c.replace('_', ' ')}" for c in category_names()]
    return texts + list(extra or [])


class TaskMatcher:
    """Finds the closest known task text with the model's own text encoder (memoised)."""

    def __init__(self, encoder, known: list[str] | None = None, *, threshold: float = MIN_SIMILARITY):
        self.encoder = encoder
        self.known = known if known is not None else known_task_texts()
        self.threshold = threshold
        self._embeddings: torch.Tensor | None = None

    def match(self, text: str) -> TaskMatch:
        from ..data.tasks import normalize_text

        q = normalize_text(text)
        for k in self.known:
            if normalize_text(k) == q:
                return TaskMatch(text, k, 1.0, True, exact=True)
        if self._embeddings is None:
            self._embeddings = torch.nn.functional.normalize(self.encoder.encode(self.known).float(), dim=-1)
        e = torch.nn.functional.normalize(self.encoder.encode([text]).float(), dim=-1)
        sims = (self._embeddings.to(e.device) @ e[0]).cpu()
        i = int(sims.argmax())
        s = float(sims[i])
        return TaskMatch(text, self.known[i], s, s >= self.threshold)

    def check(self, text: str) -> TaskMatch:
        """:meth:`match`, saying which known text the task was read as: a
        :class:`TaskReadAsWarning` for a known task in other words, an
        :class:`UnknownTaskWarning` below the threshold; nothing for a catalogue text."""
        m = self.match(text)
        if m.exact:
            return m
        if m.known:
            warnings.warn(
                f"task {text!r} is not one the model was trained on; the closest is {m.closest!r} "
                f"(similarity {m.similarity:.2f} >= {self.threshold}), read as that task",
                TaskReadAsWarning,
                stacklevel=3,
            )
        else:
            warnings.warn(
                f"task {text!r} resembles none of the tasks the model was trained on (closest: "
                f"{m.closest!r}, similarity {m.similarity:.2f} < {self.threshold}); sampling anyway, "
                "but the maps may not follow the task",
                UnknownTaskWarning,
                stacklevel=3,
            )
        return m
