"""Does the model know a task? Compare a task text with the texts it was trained on.

The model was trained on the task catalogue (:mod:`cmt_core.data.tasks`) plus one
task-free text per category ("grasp the mug"). A text that matches none of them closely
still runs (the text encoder embeds anything) but the maps may ignore it, so the pipeline
warns.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import torch

#: cosine similarity (text embeddings) below which a task counts as unknown; MiniLM puts
#: paraphrases of one task at 0.6-0.9 and unrelated sentences at 0.0-0.3
MIN_SIMILARITY = 0.5


class UnknownTaskWarning(UserWarning):
    """The task text resembles none of the tasks the model was trained on."""


@dataclass(frozen=True)
class TaskMatch:
    text: str  #: the query
    closest: str  #: the closest known text
    similarity: float  #: cosine similarity of their embeddings (1.0 for an exact match)
    known: bool  #: similarity >= MIN_SIMILARITY

    def to_dict(self) -> dict:
        return {"text": self.text, "closest": self.closest, "similarity": round(self.similarity, 4), "known": self.known}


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
                return TaskMatch(text, k, 1.0, True)
        if self._embeddings is None:
            self._embeddings = torch.nn.functional.normalize(self.encoder.encode(self.known).float(), dim=-1)
        e = torch.nn.functional.normalize(self.encoder.encode([text]).float(), dim=-1)
        sims = (self._embeddings.to(e.device) @ e[0]).cpu()
        i = int(sims.argmax())
        s = float(sims[i])
        return TaskMatch(text, self.known[i], s, s >= self.threshold)

    def check(self, text: str) -> TaskMatch:
        """:meth:`match`, warning with :class:`UnknownTaskWarning` when the task is unknown."""
        m = self.match(text)
        if not m.known:
            warnings.warn(
                f"task {text!r} resembles none of the tasks the model was trained on (closest: "
                f"{m.closest!r}, similarity {m.similarity:.2f} < {self.threshold}); sampling anyway, "
                "but the maps may not follow the task",
                UnknownTaskWarning,
                stacklevel=3,
            )
        return m
