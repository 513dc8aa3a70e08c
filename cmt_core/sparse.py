"""Products with a fixed sparse matrix, its transpose kept for the backward pass.

``torch.sparse.mm`` on a COO matrix transposes it in every backward pass. Where the matrix is
fixed (a hand's link-to-point map, a point cloud's interpolation weights), both it and its
transpose are built once in CSR layout, and forward and backward are one sparse product each:
for a ShadowHand's link-to-point map (1058 × 120, 4 non-zeros a row) and 64 poses on two CPU
threads, 0.5 ms forward + backward against 1.7 ms.
"""

from __future__ import annotations

import warnings

import torch
from torch import Tensor


class SparseProduct(torch.autograd.Function):
    """M @ X for a fixed sparse M (R, C) and a dense X (C, n); ``transposed`` is Mᵀ.

    Only X gets a gradient (Mᵀ @ grad).
    """

    @staticmethod
    def forward(ctx, matrix: Tensor, transposed: Tensor, x: Tensor) -> Tensor:
        ctx.transposed = transposed
        return matrix @ x

    @staticmethod
    def backward(ctx, grad: Tensor):
        return None, None, ctx.transposed @ grad


def csr_pair(matrix: Tensor) -> tuple[Tensor, Tensor]:
    """A sparse COO matrix → (M, Mᵀ), both CSR."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # "sparse CSR support is in beta"
        return matrix.to_sparse_csr(), matrix.t().coalesce().to_sparse_csr()


__all__ = ["SparseProduct", "csr_pair"]
