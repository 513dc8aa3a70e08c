"""The table of map kinds: what each object-centric map is, wherever it goes.

One :class:`MapKind` per map says how the map is stored (per point shape and dtype), how
the transfer model reads it (condition channels), how it is diffused (the variable x_0 in
[-1, 1] and back), what loss reconstructs it, how the correspondence prior carries it,
which values are valid and how a value is tidied before use. :class:`~cmt_core.maps.ObjectMaps`,
the maps files, the map-pair files, the model's stages and the recovery targets all read
this table, so a new kind of map is one :func:`register_map_kind` call plus its term in the
recovery energy.

Shape letters: B batch, N points, J = 16 canonical parts, C a kind's channels.

===========  =====================  ==========================  =====================
map          stored                 condition input (channels)  diffused x_0 in [-1,1]
===========  =====================  ==========================  =====================
contact      (B, N) in [0, 1]       c (1)                       2c - 1 (1)
part         (B, N) int64 in [0,J)  one-hot (J)                 2 one-hot - 1 (J)
direction    (B, N, 3) unit         d (3)                       d (3)
===========  =====================  ==========================  =====================

Decoding a sampled x_0: contact = clamp((x + 1)/2, 0, 1); part = argmax over the J channels
(restricted to the parts a caller allows), with probabilities from the clipped one-hot
estimate ``max((x + 1)/2, 0)`` renormalised (kept as ``part_probs``); direction = x / |x|.
"""

from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Callable, Iterator

import torch
import torch.nn.functional as F
from torch import Tensor

from ..parts import NUM_PARTS


def _identity(x: Tensor) -> Tensor:
    return x


def _no_problem(x: Tensor) -> str | None:
    return None


@dataclass(frozen=True)
class MapKind:
    """One kind of object-centric map (see the module docstring).

    The callables take and give tensors with the batch and point axes first:
    ``as_input(stored, dtype=float32) -> (B, N, C)`` condition channels; ``encode(stored) -> x_0``
    (B, N, C); ``decode(x_0, allowed_parts) -> (stored, extras)`` with ``extras`` a dict of
    by-products kept beside the maps (the part probabilities); ``recon_loss(output, stored)``
    the template-reconstruction loss of the raw (B, N, C) output; ``finish_carry(mean)`` what
    the prior does to the weighted mean of neighbours' condition channels; ``carried_as_x0``
    those carried channels as a diffusion variable; ``check(stored)`` a sentence naming bad
    values, or None; ``tidy(stored)`` the value as recovery and the pair files use it.
    """

    name: str
    channels: int  #: C: condition channels, and channels of the diffused variable
    point_shape: tuple[int, ...]  #: stored shape of one point's value: () or (3,)
    dtype: torch.dtype  #: stored dtype (float32 or int64)
    as_input: Callable[..., Tensor]
    encode: Callable[[Tensor], Tensor]
    decode: Callable[..., tuple[Tensor, dict]]
    recon_loss: Callable[[Tensor, Tensor], Tensor]
    carried_as_x0: Callable[[Tensor], Tensor]
    finish_carry: Callable[[Tensor], Tensor] = _identity
    check: Callable[[Tensor], "str | None"] = _no_problem
    tidy: Callable[[Tensor], Tensor] = _identity
    #: the transfer model diffuses this map (in table order: the cascade's order)
    modelled: bool = True
    description: str = field(default="", compare=False)

    @property
    def is_float(self) -> bool:
        return self.dtype.is_floating_point

    def stored(self, value) -> Tensor:
        """``value`` as a tensor of the stored dtype (integers checked for whole values)."""
        x = torch.as_tensor(value)
        if not self.is_float and x.is_floating_point():
            if not bool(torch.equal(x, x.round())):
                raise ValueError(f"the {self.name} map must hold whole numbers")
        return x.to(self.dtype)


# ----------------------------------------------------------------------------- contact
def _contact_input(c: Tensor, dtype: torch.dtype = torch.float32) -> Tensor:
    return c.to(dtype)[..., None]


def _contact_check(c: Tensor) -> str | None:
    if not bool(torch.isfinite(c).all()):
        return "contains NaN or infinity"
    if c.numel() and bool((c < -1e-4).any() or (c > 1 + 1e-4).any()):
        return f"must lie in [0, 1] (got [{float(c.min()):.3g}, {float(c.max()):.3g}])"
    return None


CONTACT = MapKind(
    name="contact",
    channels=1,
    point_shape=(),
    dtype=torch.float32,
    as_input=_contact_input,
    encode=lambda c: c.to(torch.float32)[..., None] * 2 - 1,
    decode=lambda x0, allowed_parts=None: (((x0[..., 0] + 1) / 2).clamp(0, 1), {}),
    # MSE on the linear output (a sigmoid would saturate and stall the template branch)
    recon_loss=lambda out, c: F.mse_loss(out[..., 0], c.to(out.dtype)),
    carried_as_x0=lambda carried: carried.to(torch.float32) * 2 - 1,
    check=_contact_check,
    tidy=lambda c: c.clamp(0, 1),
    description="how close the hand is to each point, in [0, 1]",
)


# ----------------------------------------------------------------------------- part
def _part_input(p: Tensor, dtype: torch.dtype = torch.float32) -> Tensor:
    return F.one_hot(p.long(), NUM_PARTS).to(dtype)


def _part_decode(x0: Tensor, allowed_parts: Tensor | None = None) -> tuple[Tensor, dict]:
    """Argmax over the J channels of the clipped one-hot estimate; ``allowed_parts`` (J,)
    or (B, J) bool gives the other parts zero probability."""
    probs = ((x0 + 1) / 2).clamp(min=0) + 1e-6
    if allowed_parts is not None:
        mask = allowed_parts.to(device=x0.device, dtype=torch.bool)
        if mask.dim() == 1:
            mask = mask[None]
        if not bool(mask.any(-1).all()):
            raise ValueError("allowed_parts must allow at least one part for every sample")
        probs = probs * mask[:, None, :]
    probs = probs / probs.sum(-1, keepdim=True)
    return probs.argmax(-1), {"part_probs": probs}


def _part_check(p: Tensor) -> str | None:
    if p.numel() and bool((p < 0).any() or (p >= NUM_PARTS).any()):
        return f"must be canonical part ids in [0, {NUM_PARTS})"
    return None


PART = MapKind(
    name="part",
    channels=NUM_PARTS,
    point_shape=(),
    dtype=torch.int64,
    as_input=_part_input,
    encode=lambda p: F.one_hot(p.long(), NUM_PARTS).to(torch.float32) * 2 - 1,
    decode=_part_decode,
    # NLL of log_softmax(output) over the J parts (paper Sec. 3.2)
    recon_loss=lambda out, p: F.cross_entropy(out.reshape(-1, NUM_PARTS), p.reshape(-1).long()),
    carried_as_x0=lambda carried: carried.to(torch.float32) * 2 - 1,
    check=_part_check,
    tidy=lambda p: p.long(),
    description="the canonical hand part nearest each point (MANO order)",
)


# ----------------------------------------------------------------------------- direction
def _direction_check(d: Tensor) -> str | None:
    if not bool(torch.isfinite(d).all()):
        return "contains NaN or infinity"
    if d.numel() and bool((d.norm(dim=-1) < 1e-6).any()):
        return "has zero vectors; every point needs a unit direction"
    return None


DIRECTION = MapKind(
    name="direction",
    channels=3,
    point_shape=(3,),
    dtype=torch.float32,
    as_input=lambda d, dtype=torch.float32: d.to(dtype),
    encode=lambda d: F.normalize(d.to(torch.float32), dim=-1),
    decode=lambda x0, allowed_parts=None: (F.normalize(x0, dim=-1, eps=1e-8), {}),
    # negative cosine to the template's directions (paper Sec. 3.2)
    recon_loss=lambda out, d: -F.cosine_similarity(out, d.to(out.dtype), dim=-1, eps=1e-8).mean(),
    carried_as_x0=lambda carried: carried.to(torch.float32),
    finish_carry=lambda mean: F.normalize(mean, dim=-1, eps=1e-8),
    check=_direction_check,
    tidy=lambda d: F.normalize(d, dim=-1),
    description="unit vector from each point towards the centre of its part",
)


#: every map kind, in cascade order; :func:`register_map_kind` adds one
MAP_KINDS: dict[str, MapKind] = {k.name: k for k in (CONTACT, PART, DIRECTION)}


def map_names() -> tuple[str, ...]:
    """Names of the registered kinds, in table order (contact first)."""
    return tuple(MAP_KINDS)


def modelled_names() -> tuple[str, ...]:
    """Names of the kinds the transfer model diffuses, in cascade order."""
    return tuple(name for name, kind in MAP_KINDS.items() if kind.modelled)


def map_kind(name: str) -> MapKind:
    """The kind called ``name``; an unknown name lists the known ones."""
    try:
        return MAP_KINDS[name]
    except KeyError:
        raise KeyError(f"unknown map {name!r}; the map kinds are {', '.join(MAP_KINDS)}") from None


def register_map_kind(kind: MapKind) -> MapKind:
    """Add ``kind`` to the table (after the others). A name already taken is refused."""
    if kind.name in MAP_KINDS:
        raise ValueError(f"a map kind called {kind.name!r} is registered already")
    if kind.channels < 1:
        raise ValueError(f"map kind {kind.name!r}: channels must be positive")
    MAP_KINDS[kind.name] = kind
    return kind


def unregister_map_kind(name: str) -> None:
    """Remove a kind added with :func:`register_map_kind` (the contact map stays)."""
    if name == "contact":
        raise ValueError("the contact map cannot be removed")
    MAP_KINDS.pop(name, None)


@contextmanager
def extra_map_kind(kind: MapKind) -> Iterator[MapKind]:
    """``with extra_map_kind(kind):`` the table holds ``kind`` inside the block only."""
    register_map_kind(kind)
    try:
        yield kind
    finally:
        unregister_map_kind(kind.name)


#: the maps every maps file needs
REQUIRED_MAPS = ("contact",)
#: the built-in kinds, in cascade order (:func:`map_names` includes registered ones)
MAP_NAMES: tuple[str, ...] = tuple(MAP_KINDS)
