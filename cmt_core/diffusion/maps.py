"""The three object-centric maps as model inputs and as diffusion variables (Sec. 3.2).

Shape letters: B batch, N points, J = 16 canonical parts.

===========  =====================  ==========================  =====================
map          stored (dataset)       condition input (channels)  diffused x_0 in [-1,1]
===========  =====================  ==========================  =====================
contact      (B, N) in [0, 1]       c (1)                       2c - 1 (1)
part         (B, N) int64 in [0,J)  one-hot (J)                 2 one-hot - 1 (J)
direction    (B, N, 3) unit         d (3)                       d (3)
===========  =====================  ==========================  =====================

Decoding a sampled x_0: contact = clamp((x + 1)/2, 0, 1); part = argmax over the J channels
(restricted to the parts a caller allows), with probabilities from the clipped one-hot
estimate ``max((x + 1)/2, 0)`` renormalised; direction = x / |x|.
"""

from __future__ import annotations

from typing import Literal

import torch
import torch.nn.functional as F
from torch import Tensor

from ..parts import NUM_PARTS

MapName = Literal["contact", "part", "direction"]
MAP_NAMES: tuple[MapName, ...] = ("contact", "part", "direction")
MAP_CHANNELS: dict[str, int] = {"contact": 1, "part": NUM_PARTS, "direction": 3}


def as_inputs(name: str, value: Tensor) -> Tensor:
    """Stored map -> condition channels (B, N, C)."""
    if name == "contact":
        return value.to(torch.float32)[..., None]
    if name == "part":
        return F.one_hot(value.long(), NUM_PARTS).to(torch.float32)
    if name == "direction":
        return value.to(torch.float32)
    raise ValueError(f"unknown map {name!r}")


def encode(name: str, value: Tensor) -> Tensor:
    """Stored map -> diffusion variable x_0 (B, N, C) in [-1, 1]."""
    if name == "contact":
        return value.to(torch.float32)[..., None] * 2 - 1
    if name == "part":
        return F.one_hot(value.long(), NUM_PARTS).to(torch.float32) * 2 - 1
    if name == "direction":
        return F.normalize(value.to(torch.float32), dim=-1)
    raise ValueError(f"unknown map {name!r}")


def carried_as_x0(name: str, carried: Tensor) -> Tensor:
    """A map carried by :func:`~cmt_core.diffusion.prior.carry_maps` (contact (B, N, 1),
    part probabilities (B, N, J), unit direction (B, N, 3)) as a diffusion variable, as
    :func:`encode` maps a stored map."""
    if name in ("contact", "part"):
        return carried.to(torch.float32) * 2 - 1
    if name == "direction":
        return carried.to(torch.float32)
    raise ValueError(f"unknown map {name!r}")


def decode(name: str, x0: Tensor, allowed_parts: Tensor | None = None) -> dict[str, Tensor]:
    """Sampled x_0 (B, N, C) -> stored-form map(s).

    ``allowed_parts``: optional (J,) or (B, J) bool, parts the caller accepts (a hand may
    lack parts); the others get zero probability and are never the argmax.
    """
    if name == "contact":
        return {"contact": ((x0[..., 0] + 1) / 2).clamp(0, 1)}
    if name == "part":
        probs = ((x0 + 1) / 2).clamp(min=0) + 1e-6
        if allowed_parts is not None:
            mask = allowed_parts.to(device=x0.device, dtype=torch.bool)
            if mask.dim() == 1:
                mask = mask[None]
            if not bool(mask.any(-1).all()):
                raise ValueError("allowed_parts must allow at least one part for every sample")
            probs = probs * mask[:, None, :]
        probs = probs / probs.sum(-1, keepdim=True)
        return {"part": probs.argmax(-1), "part_probs": probs}
    if name == "direction":
        return {"direction": F.normalize(x0, dim=-1, eps=1e-8)}
    raise ValueError(f"unknown map {name!r}")
