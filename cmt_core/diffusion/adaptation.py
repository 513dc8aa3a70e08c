"""Adaptation modules A_a and A_e (paper Sec. 3.1, Eq. 4).

``A(h_q, h_kv) = MLP(softmax(h_q W_q (h_kv W_k)^T / sqrt(d_h)) h_kv W_v W_o) + h_q``,
computed with H heads of d_h dims each (paper: 4 heads, 64 dims). A_a uses the target
feature ``h_a^t`` as queries and the template feature ``h_e`` as keys and values; A_e the
reverse. Shapes: queries (B, S_q, d), context (B, S_k, d) -> (B, S_q, d).
"""

from __future__ import annotations

import math

import torch
from torch import Tensor, nn


class CrossAttentionAdapter(nn.Module):
    """Multi-head cross attention followed by an MLP and a residual connection (Eq. 4)."""

    def __init__(self, dim: int, heads: int, head_dim: int, mlp_hidden: int):
        super().__init__()
        self.heads = heads
        self.head_dim = head_dim
        inner = heads * head_dim
        self.to_q = nn.Linear(dim, inner, bias=False)
        self.to_k = nn.Linear(dim, inner, bias=False)
        self.to_v = nn.Linear(dim, inner, bias=False)
        self.to_out = nn.Linear(inner, dim)
        self.mlp = nn.Sequential(nn.Linear(dim, mlp_hidden), nn.SiLU(), nn.Linear(mlp_hidden, dim))

    def attention(self, query: Tensor, context: Tensor) -> Tensor:
        """softmax(Q K^T / sqrt(d_h)) V, heads concatenated and projected: (B, S_q, d)."""
        b, sq, _ = query.shape
        sk = context.shape[1]
        q = self.to_q(query).view(b, sq, self.heads, self.head_dim).transpose(1, 2)
        k = self.to_k(context).view(b, sk, self.heads, self.head_dim).transpose(1, 2)
        v = self.to_v(context).view(b, sk, self.heads, self.head_dim).transpose(1, 2)
        weights = torch.softmax(q @ k.transpose(-1, -2) / math.sqrt(self.head_dim), dim=-1)
        out = (weights @ v).transpose(1, 2).reshape(b, sq, self.heads * self.head_dim)
        return self.to_out(out)

    def forward(self, query: Tensor, context: Tensor) -> Tensor:
        return self.mlp(self.attention(query, context)) + query


class PooledAdapter(nn.Module):
    """Ablation of A_a: the mean-pooled context, through an MLP, added to every query.

    The template still conditions the target, but as one vector, without attention.
    """

    def __init__(self, dim: int, mlp_hidden: int):
        super().__init__()
        self.mlp = nn.Sequential(nn.Linear(dim, mlp_hidden), nn.SiLU(), nn.Linear(mlp_hidden, dim))

    def forward(self, query: Tensor, context: Tensor) -> Tensor:
        return query + self.mlp(context.mean(dim=1, keepdim=True))
