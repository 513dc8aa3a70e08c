"""The object-side terms of the recovery energy, each with its gradient in closed form.

A recovery step on CPUs costs about as much per tensor operation as per arithmetic, so each
term below is one autograd node: its forward pass computes the per-pose value and the exact
gradient with respect to its input at once, and its backward pass is one multiplication
instead of a chain of autograd nodes. The formulas are those of
:mod:`cmt_core.recovery.energy`; ``tests/test_recovery_terms.py`` checks every gradient with
``torch.autograd.gradcheck`` in float64 and every value against the autograd expression.

Shapes: B poses, N object points in use, P hand surface points, J = 16 parts.
"""

from __future__ import annotations

import torch
from torch import Tensor

from ..maps.contact import DISTANCE_EPS
from ..vec3 import dot3, norm3


class ContactTerm(torch.autograd.Function):
    """E_cont = Σ_i (ĉ_i − c̄_i)², c̄ = exp(−(D/σ)²), D = r·exp(γ(1 − cos θ)), per pose.

    ``hand``: (B, N, 3) the hand point matched to each object point (the nearest, gathered
    with autograd); ``points``, ``normals``: (B, N, 3) object points and unit normals;
    ``target``: (B, N) the contact map ĉ. With d = h − o, r = √(|d|² + ε²), u = d / r and
    cos = n·u:

        ∂D/∂h = exp(γ(1 − cos))·((1 + γ cos)·u − γ n),   ∂c̄/∂D = −2 D c̄ / σ²,

    so ∂E/∂h = 4 (ĉ − c̄) c̄ D / σ² · ∂D/∂h. ε is the same as in
    :func:`~cmt_core.maps.contact.aligned_distance`, whose distance this reproduces.
    """

    @staticmethod
    def forward(ctx, hand: Tensor, points: Tensor, normals: Tensor, target: Tensor, gamma: float, sigma: float) -> Tensor:
        d = hand - points
        r = torch.sqrt(dot3(d, d) + DISTANCE_EPS * DISTANCE_EPS)  # (B, N)
        u = d / r[..., None]
        cos = dot3(u, normals)
        stretch = torch.exp(gamma * (1.0 - cos))
        dist = r * stretch
        c_bar = torch.exp(-((dist / sigma) ** 2))
        miss = target - c_bar
        if ctx.needs_input_grad[0]:
            scale = 4.0 / (sigma * sigma) * miss * c_bar * dist * stretch  # (B, N)
            grad = scale[..., None] * ((1.0 + gamma * cos)[..., None] * u - gamma * normals)
            ctx.save_for_backward(grad)
        return (miss * miss).sum(-1)

    @staticmethod
    def backward(ctx, grad_out: Tensor):
        (grad,) = ctx.saved_tensors
        return grad_out[:, None, None] * grad, None, None, None, None, None


class DirectionTerm(torch.autograd.Function):
    """E_dir = Σ_i w_i (1 − d̂_i·d̄_i), d̄_i = (c_i − o_i)/|c_i − o_i|, per pose.

    ``centres``: (B, N, 3) the current centre of each point's part (gathered with autograd);
    ``points``: (B, N, 3) object points; ``direction``: (B, N, 3) unit target directions d̂;
    ``weight``: (B, N). ∂E/∂c = −w (d̂ − (d̂·d̄) d̄) / |c − o| (zero where |c − o| < 1e-12,
    which :func:`torch.nn.functional.normalize` treats the same way).
    """

    @staticmethod
    def forward(ctx, centres: Tensor, points: Tensor, direction: Tensor, weight: Tensor) -> Tensor:
        v = centres - points
        length = norm3(v).clamp_min_(1e-12)  # (B, N)
        unit = v / length[..., None]
        cos = dot3(unit, direction)
        if ctx.needs_input_grad[0]:
            grad = -(weight / length)[..., None] * (direction - cos[..., None] * unit)
            ctx.save_for_backward(grad)
        return (weight * (1.0 - cos)).sum(-1)

    @staticmethod
    def backward(ctx, grad_out: Tensor):
        (grad,) = ctx.saved_tensors
        return grad_out[:, None, None] * grad, None, None, None


class HandDepthTerms(torch.autograd.Function):
    """E_pen and E_dis from the object's signed distance at the hand's surface points.

    ``sd``: (B, P) signed distance (m) of each hand point; ``parts``: (P,) its part;
    ``active``: (B, J) float, 1 where the maps ask the part to touch; ``margin`` (m),
    ``scale`` (m → the energy's unit, cm). Returns (e_pen, e_dis), each (B,):

        E_pen = scale·Σ_p ReLU(−ς_p),   E_dis = scale·Σ_j active_j·ReLU(min_{p ∈ j} ς_p − margin).

    ∂E_pen/∂ς_p = −scale where ς_p < 0; ∂E_dis/∂ς_p = scale where p attains its part's
    minimum (shared evenly among ties, as autograd shares a minimum) and that part is active
    and farther than the margin. Parts without points read a gap of 1 m.
    """

    @staticmethod
    def forward(ctx, sd: Tensor, parts: Tensor, active: Tensor, margin: float, scale: float, num_parts: int):
        b = sd.shape[0]
        index = parts[None].expand(b, -1)
        e_pen = torch.relu(-sd).sum(-1) * scale
        gap = sd.new_full((b, num_parts), 1.0).scatter_reduce(1, index, sd, "amin", include_self=True)
        pull = active * (gap > margin).to(sd.dtype)  # (B, J)
        e_dis = (torch.relu(gap - margin) * active).sum(-1) * scale
        if ctx.needs_input_grad[0]:
            at_min = (sd == gap.gather(1, index)).to(sd.dtype)  # (B, P)
            ties = torch.zeros_like(gap).scatter_add_(1, index, at_min)
            share = (pull / ties.clamp_min(1.0)).gather(1, index)
            ctx.save_for_backward(-(sd < 0).to(sd.dtype) * scale, at_min * share * scale)
        return e_pen, e_dis

    @staticmethod
    def backward(ctx, grad_pen: Tensor, grad_dis: Tensor):
        pen, dis = ctx.saved_tensors
        return grad_pen[:, None] * pen + grad_dis[:, None] * dis, None, None, None, None, None


__all__ = ["ContactTerm", "DirectionTerm", "HandDepthTerms"]
