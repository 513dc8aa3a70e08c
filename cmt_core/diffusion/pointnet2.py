"""PointNet++ U-Net in plain PyTorch (Qi et al. 2017), the backbone of every branch.

Shape letters: B batch, N input points, S_l centres at level l (S_0 = N), K_l neighbours
per centre at level l, C channels.

The geometry of a cloud (farthest-point-sampled centres, neighbour indices, interpolation
weights) depends on the points only, never on the maps or the noisy sample, so it is
computed once by :func:`build_geometry` and reused by every network, every diffusion
stage and every denoising step that sees the same points.

Two exact rewrites make the layers cheaper without changing what they compute:

* set abstraction applies the first linear layer of its MLP to the S_{l-1} points
  *before* grouping (a linear map of ``[feature, relative xyz]`` is the sum of a linear map
  of each), so the widest gather moves ``w_0`` channels instead of ``C + 3``;
* feature propagation applies its first linear layer to the coarse features before the
  inverse-distance interpolation (the weights sum to one, so the two commute).

The interpolation is a block-diagonal sparse CSR matrix per level (3 weights per row),
applied with a hand-written backward (its precomputed transpose). Grouping uses the K
nearest points within the radius (ball query, nearest first). FPS runs once per cloud:
deeper levels take prefixes of the first level's FPS order, which is what FPS would pick.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from ..sparse import SparseProduct
from .config import BackboneConfig

#: Slope of the leaky ReLU in every shared MLP. PointNet++ uses ReLU after BatchNorm; here
#: there is no normalisation (batch statistics would mix clouds and noise levels), and a
#: small negative slope keeps units from dying at the higher learning rates of short runs.
NEGATIVE_SLOPE = 0.1


@dataclass(frozen=True)
class GeometryLevel:
    """Indices of one set-abstraction level ``l`` (1..L) of one batch of clouds.

    ``xyz``: (B, S_l, 3) centres, metres.
    ``group_index``: (B * S_l * K_l,) flat row indices into the (B * S_{l-1}, C) features of
    level ``l-1``, i.e. the neighbours of each centre.
    ``group_offset``: (B, S_l, K_l, 3) neighbour minus centre, divided by the radius.
    ``interpolation``: sparse CSR (B * S_{l-1}, B * S_l) matrix whose row i holds the
    inverse-distance weights (summing to 1) of the 3 level-``l`` centres nearest to
    level-``l-1`` point i; ``interpolation @ features_l`` interpolates level-``l`` features
    down. ``interpolation_t`` is its transpose (CSR too), for the backward pass.
    Both matrices are block diagonal, one block per cloud.
    """

    xyz: Tensor
    group_index: Tensor
    group_offset: Tensor
    interpolation: Tensor
    interpolation_t: Tensor

    def split(self, start: int, stop: int, prev_rows: int) -> "GeometryLevel":
        """The level of clouds ``start:stop`` (``prev_rows`` = S_{l-1})."""
        s, k = self.group_offset.shape[1:3]
        rows = self.xyz.shape[1]
        return GeometryLevel(
            xyz=self.xyz[start:stop],
            group_index=self.group_index[start * s * k : stop * s * k] - start * prev_rows,
            group_offset=self.group_offset[start:stop],
            interpolation=_csr_block(self.interpolation, start * prev_rows, stop * prev_rows, start * rows, stop * rows),
            interpolation_t=_csr_block(self.interpolation_t, start * rows, stop * rows, start * prev_rows, stop * prev_rows),
        )


@dataclass(frozen=True)
class PointGeometry:
    """Everything the backbone needs to know about a batch of clouds (B, N, 3)."""

    points: Tensor  #: (B, N, 3) the input points, metres
    levels: tuple[GeometryLevel, ...]

    @property
    def batch_size(self) -> int:
        return self.points.shape[0]

    @property
    def num_points(self) -> int:
        return self.points.shape[1]

    def split(self, sizes: list[int]) -> list["PointGeometry"]:
        """Per-part geometries of consecutive batch slices of ``sizes`` clouds each."""
        out = []
        start = 0
        for size in sizes:
            stop = start + size
            levels = []
            prev_rows = self.num_points
            for lv in self.levels:
                levels.append(lv.split(start, stop, prev_rows))
                prev_rows = lv.xyz.shape[1]
            out.append(PointGeometry(points=self.points[start:stop], levels=tuple(levels)))
            start = stop
        return out


def _csr(crow: Tensor, col: Tensor, values: Tensor, size: tuple[int, int]) -> Tensor:
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*Sparse CSR tensor support is in beta.*")
        return torch.sparse_csr_tensor(crow, col, values, size, check_invariants=False)


def _csr_block(m: Tensor, r0: int, r1: int, c0: int, c1: int) -> Tensor:
    """Diagonal block rows r0:r1, columns c0:c1 of a block-diagonal CSR matrix."""
    crow = m.crow_indices()
    lo, hi = int(crow[r0]), int(crow[r1])
    return _csr(crow[r0 : r1 + 1] - lo, m.col_indices()[lo:hi] - c0, m.values()[lo:hi], (r1 - r0, c1 - c0))


def _interpolation_matrices(near: Tensor, weight: Tensor, coarse: int) -> tuple[Tensor, Tensor]:
    """CSR W (B*M, B*S) with ``weight[b, i, j]`` at (b*M + i, b*S + near[b, i, j]), and W^T."""
    b, m, k = near.shape
    dev = near.device
    near, order = near.sort(dim=-1)  # CSR wants sorted columns within a row
    weight = weight.gather(-1, order)
    col = _flat(near, coarse)
    val = weight.reshape(-1)
    crow = torch.arange(0, b * m * k + 1, k, device=dev)
    w = _csr(crow, col, val, (b * m, b * coarse))
    # transpose: a stable sort by column keeps the original rows in increasing order
    col_order = torch.sort(col, stable=True).indices
    row = torch.arange(b * m, device=dev).repeat_interleave(k)
    counts = torch.bincount(col, minlength=b * coarse)
    crow_t = torch.zeros(b * coarse + 1, dtype=torch.long, device=dev)
    crow_t[1:] = counts.cumsum(0)
    w_t = _csr(crow_t, row[col_order], val[col_order], (b * coarse, b * m))
    return w, w_t


def farthest_point_sample(xyz: Tensor, num: int) -> Tensor:
    """Indices (B, S) of ``num`` farthest-point-sampled points of ``xyz`` (B, M, 3).

    Deterministic: starts from point 0 of every cloud. The loop is sequential in S, so it
    runs on per-coordinate planes (no reduction over the size-3 axis) and, for CPU tensors,
    in NumPy, whose per-call overhead is a fraction of torch's.
    """
    b, m, _ = xyz.shape
    if num > m:
        raise ValueError(f"cannot sample {num} centres from {m} points")
    if num == m:
        return torch.arange(m, device=xyz.device).expand(b, m).contiguous()
    if xyz.device.type == "cpu":
        return torch.from_numpy(_fps_numpy(xyz.detach().to(torch.float32).numpy(), num))
    return _fps_torch(xyz.detach(), num)


def _fps_numpy(x: np.ndarray, num: int) -> np.ndarray:
    b, m, _ = x.shape
    planes = [np.ascontiguousarray(x[..., k]) for k in range(3)]
    index = np.empty((b, num), np.int64)
    dist = np.full((b, m), np.inf, np.float32)
    acc = np.empty((b, m), np.float32)
    tmp = np.empty((b, m), np.float32)
    farthest = np.zeros(b, np.int64)
    rows = np.arange(b)
    for i in range(num):
        index[:, i] = farthest
        for k, plane in enumerate(planes):
            out = acc if k == 0 else tmp
            np.subtract(plane, plane[rows, farthest][:, None], out=out)
            np.multiply(out, out, out=out)
            if k:
                acc += tmp
        np.minimum(dist, acc, out=dist)
        farthest = dist.argmax(-1)
    return index


def _fps_torch(xyz: Tensor, num: int) -> Tensor:
    b, m, _ = xyz.shape
    planes = xyz.permute(2, 0, 1).contiguous()  # (3, B, M)
    index = torch.empty(b, num, dtype=torch.long, device=xyz.device)
    dist = torch.full((b, m), float("inf"), dtype=xyz.dtype, device=xyz.device)
    farthest = torch.zeros(b, 1, dtype=torch.long, device=xyz.device)
    for i in range(num):
        index[:, i] = farthest[:, 0]
        centre = torch.gather(planes, 2, farthest[None].expand(3, b, 1))  # (3, B, 1)
        d = (planes - centre).square().sum(0)
        dist = torch.minimum(dist, d)
        farthest = dist.argmax(-1, keepdim=True)
    return index


def _gather_points(x: Tensor, index: Tensor) -> Tensor:
    """x (B, M, C), index (B, S) -> (B, S, C)."""
    return torch.gather(x, 1, index[..., None].expand(-1, -1, x.shape[-1]))


def _flat(index: Tensor, rows: int) -> Tensor:
    """Per-cloud indices (B, ...) into rows of a (B * rows, C) matrix, flattened."""
    b = index.shape[0]
    offsets = (torch.arange(b, device=index.device) * rows).view(b, *([1] * (index.dim() - 1)))
    return (index + offsets).reshape(-1)


@torch.no_grad()
def build_geometry(points: Tensor, config: BackboneConfig, fps_index: Tensor | None = None) -> PointGeometry:
    """FPS centres, radius-limited kNN groups and interpolation weights for ``points``.

    points: (B, N, 3), metres. Needs N >= ``config.npoints[0]``. ``fps_index`` (B, S_1):
    the farthest-point order of the clouds if already known (:func:`build_geometries`).

    FPS runs once: the level-``l`` centres are the first S_l of the level-1 centres, which
    is exactly what FPS of level ``l-1`` from the same start point would choose (each FPS
    prefix is the FPS of the set it was drawn from).
    """
    if points.dim() != 3 or points.shape[-1] != 3:
        raise ValueError(f"points must be (B, N, 3), got {tuple(points.shape)}")
    b, n, _ = points.shape
    if n < config.min_points:
        raise ValueError(
            f"the backbone needs at least {config.min_points} points per cloud, got {n}; "
            "resample the cloud or use a config with smaller backbone.npoints"
        )
    points = points.detach()
    if fps_index is None:
        fps_index = farthest_point_sample(points, config.npoints[0])
    fps_index = fps_index.to(points.device)
    prev = points
    levels = []
    for depth, (npoint, radius, k) in enumerate(zip(config.npoints, config.radii, config.nsamples)):
        m = prev.shape[1]
        if depth == 0:
            centres = _gather_points(prev, fps_index[:, :npoint])
        else:
            centres = prev[:, :npoint]  # FPS prefix property
        k_eff = min(k, m)
        d2 = torch.cdist(centres, prev).square()  # (B, S, M)
        dist, nbr = d2.topk(k_eff, dim=-1, largest=False)  # ascending distance
        nbr = torch.where(dist > radius * radius, nbr[..., :1], nbr)
        grouped = _gather_points(prev, nbr.reshape(b, -1)).view(b, npoint, k_eff, 3)
        offset = (grouped - centres[:, :, None]) / radius
        # interpolation: each level-(l-1) point from its k_int nearest level-l centres
        k_int = min(3, npoint)
        dist_b, near = d2.transpose(1, 2).topk(k_int, dim=-1, largest=False)  # (B, M, k_int)
        w = 1.0 / (dist_b + 1e-10)
        w = w / w.sum(-1, keepdim=True)
        interpolation, interpolation_t = _interpolation_matrices(near, w, npoint)
        levels.append(
            GeometryLevel(
                xyz=centres,
                group_index=_flat(nbr, m),
                group_offset=offset,
                interpolation=interpolation,
                interpolation_t=interpolation_t,
            )
        )
        prev = centres
    return PointGeometry(points=points, levels=tuple(levels))


def build_geometries(config: BackboneConfig, *clouds: Tensor) -> tuple[PointGeometry, ...]:
    """Geometry of several batches of clouds; those with equal N are built in one pass."""
    shapes = {tuple(c.shape[1:]) for c in clouds}
    if len(clouds) < 2 or len(shapes) > 1:
        return tuple(build_geometry(c, config) for c in clouds)
    joint = build_geometry(torch.cat([c.detach() for c in clouds], dim=0), config)
    return tuple(joint.split([c.shape[0] for c in clouds]))


class SetAbstraction(nn.Module):
    """Group K neighbours around each of S centres, shared MLP (leaky ReLU), max-pool.

    (B, S_{l-1}, C_in) features of level l-1 -> (B, S_l, C_out) features of level l.
    The first layer ``W [f, (x - c)/r] + b`` is split as ``(W_f f + b)`` on the S_{l-1}
    points (before grouping) plus ``W_x (x - c)/r`` on the groups.
    """

    def __init__(self, in_channels: int, widths: tuple[int, ...]):
        super().__init__()
        self.feature_in = nn.Linear(in_channels, widths[0])
        self.offset_in = nn.Linear(3, widths[0], bias=False)
        self.layers = nn.ModuleList(nn.Linear(a, b) for a, b in zip(widths, widths[1:]))
        self.out_channels = widths[-1]

    def forward(self, features: Tensor, level: GeometryLevel) -> Tensor:
        b, s, k, _ = level.group_offset.shape
        h = self.feature_in(features)  # (B, S_{l-1}, w0), before grouping
        h = h.reshape(-1, h.shape[-1]).index_select(0, level.group_index)  # (B*S*K, w0)
        h = h.addmm_(level.group_offset.reshape(-1, 3), self.offset_in.weight.t())  # h is a fresh gather
        h = F.leaky_relu(h, NEGATIVE_SLOPE, inplace=True)
        for layer in self.layers:
            h = F.leaky_relu(layer(h), NEGATIVE_SLOPE, inplace=True)
        return h.view(b, s, k, -1).amax(dim=2)


class FeaturePropagation(nn.Module):
    """Interpolate level-l features onto level l-1, add the skip, shared MLP (leaky ReLU).

    The first layer ``W [interp(f_l), skip] + b`` is split as ``interp(W_f f_l + b)`` (the
    interpolation weights sum to one) plus ``W_s skip``. Optional FiLM conditioning: a
    (B, cond_dim) vector scales and shifts the first layer's output
    (``h * (1 + scale) + shift``), which is how the timestep and the task text reach the
    decoder.
    """

    def __init__(self, coarse_channels: int, skip_channels: int, widths: tuple[int, ...], cond_dim: int = 0):
        super().__init__()
        self.coarse_in = nn.Linear(coarse_channels, widths[0])
        self.skip_in = nn.Linear(skip_channels, widths[0], bias=False) if skip_channels else None
        self.film = nn.Linear(cond_dim, 2 * widths[0]) if cond_dim else None
        self.layers = nn.ModuleList(nn.Linear(a, b) for a, b in zip(widths, widths[1:]))
        self.out_channels = widths[-1]

    def forward(self, coarse: Tensor, skip: Tensor | None, level: GeometryLevel, cond: Tensor | None = None) -> Tensor:
        b = coarse.shape[0]
        h = self.coarse_in(coarse)
        flat = h.reshape(-1, h.shape[-1])
        if torch.is_grad_enabled():
            h = SparseProduct.apply(level.interpolation, level.interpolation_t, flat)
        else:  # sampling: skip the autograd.Function machinery
            h = level.interpolation @ flat
        if self.skip_in is not None:
            h = h.addmm_(skip.reshape(-1, skip.shape[-1]), self.skip_in.weight.t())  # fresh product
        h = h.view(b, -1, h.shape[-1])
        if self.film is not None:
            if cond is None:
                raise ValueError("this feature-propagation layer needs a condition vector")
            scale, shift = self.film(cond)[:, None, :].chunk(2, dim=-1)
            h = torch.addcmul(shift, h, 1 + scale)
        h = F.leaky_relu(h, NEGATIVE_SLOPE, inplace=True)
        for layer in self.layers:
            h = F.leaky_relu(layer(h), NEGATIVE_SLOPE, inplace=True)
        return h


class PointNet2UNet(nn.Module):
    """L set-abstraction layers (encoder) and L feature-propagation layers (decoder).

    ``encode(geometry, features)``: features (B, N, C_in) -> list of per-level features
    [(B, S_1, C_1), ..., (B, S_L, d)]; the last one is the bottleneck (``h``).
    ``decode(geometry, encoded, bottleneck, skip0, cond)``: back to (B, N, C_out) using
    the encoder's features as skips; ``skip0`` (B, N, C_skip0) is the level-0 skip.
    """

    def __init__(self, config: BackboneConfig, in_channels: int, skip0_channels: int, cond_dim: int = 0):
        super().__init__()
        self.config = config
        sa = []
        c = in_channels
        for widths in config.sa_widths:
            sa.append(SetAbstraction(c, widths))
            c = widths[-1]
        self.sa = nn.ModuleList(sa)
        skips = [skip0_channels] + [w[-1] for w in config.sa_widths[:-1]]  # level 0..L-1
        fp = []
        for i, widths in enumerate(config.fp_widths):
            level = len(config.npoints) - i  # from level `level` to `level - 1`
            fp.append(FeaturePropagation(c, skips[level - 1], widths, cond_dim))
            c = widths[-1]
        self.fp = nn.ModuleList(fp)
        self.out_channels = c
        self.feature_dim = config.feature_dim

    def encode(self, geometry: PointGeometry, features: Tensor) -> list[Tensor]:
        out = []
        h = features
        for layer, level in zip(self.sa, geometry.levels):
            h = layer(h, level)
            out.append(h)
        return out

    def decode(
        self,
        geometry: PointGeometry,
        encoded: list[Tensor],
        bottleneck: Tensor,
        skip0: Tensor | None,
        cond: Tensor | None = None,
    ) -> Tensor:
        skips = [skip0] + encoded[:-1]
        h = bottleneck
        n_levels = len(geometry.levels)
        for i, layer in enumerate(self.fp):
            level = n_levels - i
            h = layer(h, skips[level - 1], geometry.levels[level - 1], cond)
        return h
