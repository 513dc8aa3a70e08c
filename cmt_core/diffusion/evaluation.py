"""Does a transfer model transfer? Map scores on held-out pairs, next to no-learning baselines.

Shape letters: B pairs, N target points.

``cmt eval-model`` runs :func:`evaluate`. For each pair the model samples the target's maps
from the template's (DDIM), and the same scores are computed for maps that need no
learning:

* the **nearest-template copy**: each target point takes the maps of its nearest template
  point, in metres (the objects of a category share their canonical frame) and in the
  normalised frame (bounding box centred and scaled per axis, :mod:`.prior`);
* the **all-zero** contact map.

Scores (:func:`score_maps`), averaged over pairs: contact RMS per point, contact IoU of the
points with contact >= 0.5 (what the robust filter and recovery use), part accuracy and
direction cosine on the true contact points. The **template sensitivity** asks whether the
maps follow the template: the same target is sampled once with its own template and once
with the template of another pair of the same category, task and target (another template
grasp or instance); the mean absolute change of the contact map is set beside the change
of the nearest copies of the two templates (what following the template would give).

Splits (:func:`select_pairs`): ``seen``, held-out target instances of the seen categories
with a template that is not held out; ``unseen``, pairs of the unseen categories from
their template instance (generator seed 0).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Literal, Sequence

import torch
from torch import Tensor

from ..maps.object_maps import ObjectMaps
from .data import PairSource, collate_map_pairs
from .prior import correspondence

Split = Literal["seen", "unseen"]
#: Held-out instances of the shipped training recipe (``configs/shipped.toml``).
DEFAULT_HELD_OUT = "_000[78]$"
TEMPLATE_INSTANCE = "_0000$"


def score_maps(contact: Tensor, part: Tensor, direction: Tensor, truth: dict) -> dict[str, float]:
    """contact (B, N), part (B, N), direction (B, N, 3) against the batch's true target maps."""
    t = truth["target_contact"] > 0.5
    p = contact > 0.5
    rms = (contact - truth["target_contact"]).square().mean(-1).sqrt().mean()
    union = (p | t).sum(-1)
    iou = torch.where(union > 0, (p & t).sum(-1) / union.clamp(min=1), torch.ones(union.shape)).float().mean()
    on = t.sum().clamp(min=1)
    acc = ((part == truth["target_part"]) & t).sum() / on
    cos = ((direction * truth["target_direction"]).sum(-1) * t).sum() / on
    return {"contact_rms": float(rms), "contact_iou": float(iou), "part_acc": float(acc), "direction_cos": float(cos)}


def nearest_copy(batch: dict, normalise: bool) -> tuple[Tensor, Tensor, Tensor]:
    """The template's maps at each target point's nearest template point: (B, N) contact,
    (B, N) part, (B, N, 3) direction."""
    idx, _, _ = correspondence(batch["template_points"], batch["target_points"], k=1, normalise=normalise)
    idx = idx[..., 0]
    take = lambda v: v.gather(1, idx if v.dim() == 2 else idx[..., None].expand(-1, -1, v.shape[-1]))  # noqa: E731
    return take(batch["template_contact"]), take(batch["template_part"]), take(batch["template_direction"])


def category_of(object_id: str) -> str:
    """``"mug/mug_0007"`` -> ``"mug"``."""
    return object_id.split("/", 1)[0]


def select_pairs(dataset: PairSource, split: Split, held_out: str = DEFAULT_HELD_OUT, max_pairs: int | None = None) -> list[int]:
    """Indices of the pairs of a split (see the module docstring), evenly thinned to at most
    ``max_pairs``."""
    from ..data.categories import CATEGORIES

    held = re.compile(held_out)
    first = re.compile(TEMPLATE_INSTANCE)
    out = []
    for i in range(len(dataset)):
        target, template = dataset.object_id(i), dataset.template_id(i)
        cat = CATEGORIES.get(category_of(target))
        if cat is None:
            continue
        if split == "seen" and cat.split == "seen" and held.search(target) and not held.search(template):
            out.append(i)
        elif split == "unseen" and cat.split == "unseen" and first.search(template):
            out.append(i)
    if max_pairs is not None and len(out) > max_pairs:
        out = [out[round(j * (len(out) - 1) / max(max_pairs - 1, 1))] for j in range(max_pairs)]
    return out


@dataclass
class Evaluation:
    """Scores of the model and of the baselines on one split."""

    split: str
    pairs: int
    rows: dict[str, dict[str, float]] = field(default_factory=dict)
    sensitivity: dict[str, float] = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"split": self.split, "pairs": self.pairs, "rows": self.rows, "template_sensitivity": self.sensitivity}


def sample_batch(model, batch: dict, steps: int, generator: torch.Generator, stop_after: str | None = None) -> ObjectMaps:
    """The target maps of a map-pair batch (:func:`~.data.collate_map_pairs`) sampled from its
    template maps and texts with DDIM-``steps`` (training's validation and :func:`evaluate`)."""
    return model.sample(batch["template_points"], ObjectMaps.from_batch(batch, "template"), batch["target_points"],
                        texts=batch["task_text"], sampler="ddim", steps=steps, generator=generator,
                        stop_after=stop_after)


def _swap_partner(dataset: PairSource, indices: Sequence[int]) -> dict[int, int]:
    """For each pair, another pair of the same folder (category, task, hand) and target, whose
    template is another template grasp where one exists (else another instance's version)."""
    files = getattr(dataset, "files", None)
    groups: dict[tuple[str, str], list[int]] = {}
    for i in indices:
        groups.setdefault((str(files[i].parent) if files else "", dataset.object_id(i)), []).append(i)

    def grasp(i: int) -> str:
        return files[i].stem.rsplit("_g", 1)[-1] if files else ""

    partner = {}
    for members in groups.values():
        for j, a in enumerate(members):
            others = [b for b in members if grasp(b) != grasp(a)] or [b for b in members if b != a]
            if others:
                partner[a] = others[j % len(others)]
    return partner


@torch.no_grad()
def evaluate(model, dataset: PairSource, indices: Sequence[int], *, split: str = "seen", steps: int = 50,
             seed: int = 0, batch_size: int = 16, progress: bool = False) -> Evaluation:
    """Score ``model`` and the baselines on ``indices`` of ``dataset`` (see the module docstring)."""
    from tqdm.auto import tqdm

    result = Evaluation(split=split, pairs=len(indices))
    if not indices:
        return result
    gen = torch.Generator(device=model.device).manual_seed(seed)
    sums: dict[str, dict[str, float]] = {}
    names = ("model", "nearest copy (normalised)", "nearest copy (metres)", "all-zero contact")
    predicted: dict[int, Tensor] = {}
    copies: dict[int, Tensor] = {}
    bar = tqdm(total=len(indices), desc="cmt eval-model", unit="pair", disable=not progress)
    for start in range(0, len(indices), batch_size):
        chunk = list(indices[start : start + batch_size])
        batch = collate_map_pairs([dataset[i] for i in chunk])
        out = sample_batch(model, batch, steps, gen)
        maps = {
            "model": (out["contact"].cpu(), out["part"].cpu(), out["direction"].cpu()),
            "nearest copy (normalised)": nearest_copy(batch, True),
            "nearest copy (metres)": nearest_copy(batch, False),
            "all-zero contact": (torch.zeros_like(batch["target_contact"]), torch.zeros_like(batch["target_part"]),
                                 torch.zeros_like(batch["target_direction"])),
        }
        for name in names:
            s = score_maps(*maps[name], batch)
            acc = sums.setdefault(name, {k: 0.0 for k in s})
            for k, v in s.items():
                acc[k] += v * len(chunk)
        for j, i in enumerate(chunk):
            predicted[i] = out["contact"][j].cpu()
            copies[i] = maps["nearest copy (normalised)"][0][j]
        bar.update(len(chunk))
    bar.close()
    result.rows = {name: {k: v / len(indices) for k, v in sums[name].items()} for name in names}
    result.sensitivity = template_sensitivity(model, dataset, indices, predicted, copies, steps=steps, seed=seed,
                                              batch_size=batch_size)
    return result


@torch.no_grad()
def template_sensitivity(model, dataset: PairSource, indices: Sequence[int], predicted: dict[int, Tensor],
                         copies: dict[int, Tensor], *, steps: int, seed: int, batch_size: int) -> dict[str, float]:
    """Mean |contact(own template) − contact(other template)| over points, same target and
    text: for the model's samples, and for the normalised nearest copies of the two templates.
    Pairs without a partner (a target with one template) are left out."""
    partner = _swap_partner(dataset, indices)
    if not partner:
        return {}
    gen = torch.Generator(device=model.device).manual_seed(seed + 1)
    own, copy_change = [], []
    items = sorted(partner.items())
    for start in range(0, len(items), batch_size):
        chunk = items[start : start + batch_size]
        swapped = []
        for a, b in chunk:
            pa, pb = dataset[a], dataset[b]
            mixed = dict(pa)
            for key in ("template_points", "template_contact", "template_part", "template_direction"):
                mixed[key] = pb[key]
            swapped.append(mixed)
        batch = collate_map_pairs(swapped)
        out = sample_batch(model, batch, steps, gen)["contact"].cpu()
        copy_b = nearest_copy(batch, True)[0]
        for j, (a, _) in enumerate(chunk):
            own.append((predicted[a] - out[j]).abs().mean())
            copy_change.append((copies[a] - copy_b[j]).abs().mean())
    change = float(torch.stack(own).mean())
    expected = float(torch.stack(copy_change).mean())
    return {"pairs": len(items), "model_change": change, "copy_change": expected,
            "ratio": change / expected if expected > 0 else float("nan")}
