"""Reductions over a last axis of three coordinates, in the form CPUs run fastest.

On CPUs, torch reduces a short last axis several times slower than it multiplies by a
vector, so a sum over three coordinates is written as a product with ``ones(3)``. The hot
loops of grasp recovery (contact and direction terms, the grid SDF, the nearest-point search)
read dot products and lengths of 3-vectors this way; the figures are in
``docs/performance.md`` (``benchmarks/bench_vec3.py``).

These are meant for values without autograd or inside custom autograd functions: ``norm3``
has an infinite derivative at 0, as ``sqrt`` does.
"""

from __future__ import annotations

import torch
from torch import Tensor


def sum3(a: Tensor) -> Tensor:
    """(..., 3) → (...): the sum over the last axis."""
    return a @ a.new_ones(a.shape[-1])


def dot3(a: Tensor, b: Tensor) -> Tensor:
    """(..., 3), (..., 3) → (...): a·b over the last axis."""
    return sum3(a * b)


def norm3(a: Tensor) -> Tensor:
    """(..., 3) → (...): the Euclidean length over the last axis."""
    return sum3(a * a).sqrt()


__all__ = ["dot3", "norm3", "sum3"]
