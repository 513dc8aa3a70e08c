"""A hand made of rigid links with collision primitives: the shared machinery.

Subclasses provide the kinematics (:meth:`ArticulatedHand.link_transforms`); this class
samples the surface once from the primitives, then maps surface points, normals, keypoints
and part centres through the link transforms, and evaluates the signed distance of the
primitives. The URDF hands and MANO's built-in hand are both articulated hands.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass
from typing import Sequence

import numpy as np
import torch
from torch import Tensor

from ..parts import NUM_PARTS
from ..sparse import SparseProduct, csr_pair
from .model import HandModel, HandState
from .primitives import (
    Primitive,
    farthest_point_indices,
    local_signed_distance,
    primitives_to_tensors,
    sample_primitive_surface,
)


@dataclass(frozen=True)
class Keypoint:
    """A named point fixed in a link's frame (metres)."""

    name: str
    link: str
    xyz: tuple[float, float, float]
    fingertip: bool = False


def transform_columns(T: Tensor) -> Tensor:
    """(B, L, 4, 4) link transforms → (4L, 3B): row 4l + k, column 3b + i holds T[b, l, i, k],
    the layout the point maps of :class:`ArticulatedHand` multiply."""
    b, L = T.shape[:2]
    return T[:, :, :3, :].permute(1, 3, 0, 2).reshape(4 * L, 3 * b)


class ArticulatedHand(HandModel):
    """Base of hands built from rigid links carrying collision primitives.

    Subclasses must set ``link_names`` (L) before calling :meth:`_build_geometry`, and
    implement :meth:`link_transforms`.
    """

    link_names: list[str]
    #: index in ``link_names`` of a link whose transform is the root transform, or None
    #: (then :meth:`forward` computes the root transform from the pose)
    _root_link: int | None = None

    @property
    def link_bodies(self) -> list[int]:
        """(L,) rigid body of each link: links that never move relative to each other share
        one (default: every link its own body)."""
        return list(range(len(self.link_names)))

    @abc.abstractmethod
    def link_transforms(self, pose: Tensor) -> Tensor:
        """(B, 9 + D) pose → (B, L, 4, 4) world transforms of every link in ``link_names``."""

    # ------------------------------------------------------------------ set-up
    def _build_geometry(
        self,
        primitives: Sequence[Primitive],
        link_parts: dict[str, int],
        keypoints: Sequence[Keypoint],
        num_surface_points: int = 1024,
        seed: int = 0,
    ) -> None:
        """Sample the surface and stack the geometry (call at the end of ``__init__``).

        ``link_parts`` maps links to canonical part ids; links absent from it collide but
        carry no surface points (a forearm, say). Surface points that fall inside another
        primitive at the open pose (overlaps at joints) are discarded, then
        ``num_surface_points`` are kept by farthest-point sampling.
        """
        index = {n: i for i, n in enumerate(self.link_names)}
        for p in primitives:
            if p.link not in index:
                raise ValueError(f"{self.name}: primitive on unknown link {p.link!r}")
        self.primitives = list(primitives)
        prim = primitives_to_tensors(self.primitives, index)
        self._prim_kinds = prim["kinds"].to(self.device)
        #: (M,) kind code of each collision primitive (:data:`~cmt_core.hands.primitives.KIND_CODES`)
        self.primitive_kinds = self._prim_kinds
        self._prim_dims = prim["dims"].to(self.device, self.dtype)
        self._prim_origins = prim["origins"].to(self.device, self.dtype)
        #: (M, F, 4) face planes of the convex pieces, None when the hand has none
        self._prim_planes = prim["planes"].to(self.device, self.dtype) if "planes" in prim else None
        self.primitive_links = prim["links"].to(self.device)

        open_pose = self.make_pose(batch_size=1)
        with torch.no_grad():
            open_links = self.link_transforms(open_pose)[0].double().cpu().numpy()  # (L, 4, 4)

        rng = np.random.default_rng(seed)
        surface_prims = [p for p in self.primitives if p.link in link_parts]
        if not surface_prims:
            raise ValueError(
                f"{self.name}: no collision primitive lies on a link with a canonical part "
                f"(mapped links: {sorted(link_parts)}): map links that collide (box, cylinder, sphere, capsule, "
                "convex piece, or a mesh, which cmt fits; `cmt hands fit-primitives` shows the fit)"
            )
        total_area = sum(p.area for p in surface_prims)
        oversample = 6 * num_surface_points
        pts_l, nrm_l, link_l = [], [], []
        for p in surface_prims:
            n = max(8, int(round(oversample * p.area / total_area)))
            pts, nrm = sample_primitive_surface(p, n, rng)
            pts_l.append(pts)
            nrm_l.append(nrm)
            link_l.append(np.full(n, index[p.link]))
        local_pts = np.concatenate(pts_l)
        local_nrm = np.concatenate(nrm_l)
        links = np.concatenate(link_l)
        # world positions at the open pose, to reject points buried in other primitives
        T = open_links[links]
        world = np.einsum("nij,nj->ni", T[:, :3, :3], local_pts) + T[:, :3, 3]
        sd = self.primitive_distances(
            torch.as_tensor(world, dtype=self.dtype, device=self.device)[None],
            torch.as_tensor(open_links, dtype=self.dtype, device=self.device)[None],
        )[0]  # (M, n)
        # a point on a face two touching primitives share is inside the hand too: nudged
        # 0.5 mm out along its normal it would still be inside the neighbour
        world_n = np.einsum("nij,nj->ni", T[:, :3, :3], local_nrm)
        sd_out = self.primitive_distances(
            torch.as_tensor(world + 5e-4 * world_n, dtype=self.dtype, device=self.device)[None],
            torch.as_tensor(open_links, dtype=self.dtype, device=self.device)[None],
        )[0]
        inside_other = ((sd < -1e-4) | (sd_out < 0)).any(dim=0).cpu().numpy()
        keep = np.nonzero(~inside_other)[0]
        if keep.size < num_surface_points:
            keep = np.arange(local_pts.shape[0])
        chosen = keep[farthest_point_indices(world[keep], num_surface_points, seed=seed)]
        chosen = chosen[np.argsort(links[chosen], kind="stable")]  # surface points grouped by link
        self._surf_local = torch.as_tensor(local_pts[chosen], dtype=self.dtype, device=self.device)
        self._surf_normal_local = torch.as_tensor(local_nrm[chosen], dtype=self.dtype, device=self.device)
        self.surface_links = torch.as_tensor(links[chosen], dtype=torch.long, device=self.device)
        parts_of_link = np.full(len(self.link_names), -1)
        for link, part in link_parts.items():
            parts_of_link[index[link]] = part
        self.surface_parts = torch.as_tensor(parts_of_link[links[chosen]], dtype=torch.long, device=self.device)

        # part averaging matrix (J, P)
        onehot = torch.nn.functional.one_hot(self.surface_parts, NUM_PARTS).to(self.dtype).T
        self._part_average = onehot / onehot.sum(-1, keepdim=True).clamp_min(1)

        for k in keypoints:
            if k.link not in index:
                raise ValueError(f"{self.name}: keypoint {k.name!r} on unknown link {k.link!r}")
        self.keypoint_names = [k.name for k in keypoints]
        self._kp_local = torch.tensor([k.xyz for k in keypoints], dtype=self.dtype, device=self.device).reshape(-1, 3)
        self._kp_links = torch.tensor([index[k.link] for k in keypoints], dtype=torch.long, device=self.device)
        self.keypoint_parts = torch.tensor(
            [int(parts_of_link[index[k.link]]) for k in keypoints], dtype=torch.long, device=self.device
        )
        tips = [i for i, k in enumerate(keypoints) if k.fingertip]
        self.fingertip_names = [keypoints[i].name for i in tips]
        self._tip_index = torch.tensor(tips, dtype=torch.long, device=self.device)
        self.fingertip_parts = torch.tensor(
            [int(parts_of_link[index[keypoints[i].link]]) for i in tips], dtype=torch.long, device=self.device
        )
        self._build_point_maps()

    def _build_point_maps(self) -> None:
        """Sparse maps from link transforms to the points :meth:`forward` returns.

        Every returned point (surface point, keypoint, part centre) is a fixed combination
        of link-transform entries: surface point p on link l is Σ_k x̃_k·T_l[:3, k] with
        x̃ = (x, y, z, 1) its homogeneous local position, a keypoint likewise, and a part
        centre the mean of its surface points. Stacking the transforms' top three rows as a
        (4L, 3B) matrix turns all of them into one sparse product (4 non-zeros a row; CSR,
        with its transpose kept for the backward pass, see :mod:`cmt_core.sparse`), and
        the surface normals (x̃ = (n, 0)) into a second. On CPUs this beats transforming per
        link block, forward and backward, because it is a handful of operations whatever the
        number of links (docs/speed.md).
        """
        L, P = len(self.link_names), self._surf_local.shape[0]
        ones = torch.ones(P, 1, dtype=self.dtype, device=self.device)
        pts = self._link_rows(self.surface_links, torch.cat([self._surf_local, ones], -1), L)
        kps = self._link_rows(self._kp_links, torch.cat([self._kp_local, ones[: len(self._kp_links)]], -1), L)
        centres = (self._part_average @ pts.to_dense()).to_sparse()
        self._point_map = torch.cat([pts, kps, centres]).coalesce()  # (P + K + J, 4L)
        self._point_csr, self._point_csr_t = csr_pair(self._point_map)
        self._centre_map = centres.to_dense()  # (J, 4L), for part centres alone
        self._normal_map = self._link_rows(self.surface_links, torch.cat([self._surf_normal_local, 0 * ones], -1), L)

    def _link_rows(self, links: Tensor, local: Tensor, num_links: int) -> Tensor:
        """(R,) links, (R, 4) homogeneous local coordinates → sparse (R, 4L) map rows."""
        r = links.shape[0]
        rows = torch.arange(r, device=self.device).repeat_interleave(4)
        cols = (links[:, None] * 4 + torch.arange(4, device=self.device)).reshape(-1)
        return torch.sparse_coo_tensor(torch.stack([rows, cols]), local.reshape(-1), (r, 4 * num_links), check_invariants=True).coalesce()

    # ------------------------------------------------------------------ forward
    def forward(self, pose: Tensor) -> HandState:
        if pose.ndim != 2 or pose.shape[1] != self.pose_dim:
            raise ValueError(f"{self.name}: pose must have shape (B, {self.pose_dim}), got {tuple(pose.shape)}")
        T = self.link_transforms(pose)  # (B, L, 4, 4)
        b = T.shape[0]
        columns = transform_columns(T)
        out = SparseProduct.apply(self._point_csr, self._point_csr_t, columns)
        out = out.reshape(-1, b, 3).transpose(0, 1)  # (B, P + K + J, 3)
        p, k = self._surf_local.shape[0], self._kp_local.shape[0]
        pts, kps, centres = out.split([p, k, NUM_PARTS], dim=1)
        # normals on first read (grasp recovery never reads them)
        nrm = lambda: torch.sparse.mm(self._normal_map, columns).reshape(p, b, 3).transpose(0, 1)  # noqa: E731
        root = self.root_transform(pose) if self._root_link is None else T[:, self._root_link]
        return HandState(
            pose=pose,
            root_transform=root,
            surface_points=pts,
            surface_normals=nrm,
            keypoints=kps,
            fingertips=kps[:, self._tip_index],
            part_centres=centres,
            link_transforms=T,
        )

    def part_centres(self, pose: Tensor) -> Tensor:
        """(B, 9 + D) → (B, J, 3): :meth:`forward`'s part centres without its surface points."""
        T = self.link_transforms(pose)
        b = T.shape[0]
        return (self._centre_map @ transform_columns(T)).reshape(-1, b, 3).transpose(0, 1)

    def primitive_distances(self, points: Tensor, link_transforms: Tensor) -> Tensor:
        """points (B, N, 3), link transforms (B, L, 4, 4) → (B, M, N) per-primitive distance."""
        Tm = link_transforms[:, self.primitive_links] @ self._prim_origins  # (B, M, 4, 4)
        R, t = Tm[..., :3, :3], Tm[..., :3, 3]
        local = (points[:, None, :, :] - t[:, :, None, :]) @ R  # (B, M, N, 3) = Rᵀ(p − t)
        return local_signed_distance(self._prim_kinds, self._prim_dims, local, self._prim_planes)

    def primitive_pair_distances(self, points: Tensor, primitives: Tensor, link_transforms: Tensor) -> Tensor:
        """points (B, K, 3), primitive indices (B, K), link transforms (B, L, 4, 4) → (B, K)
        signed distance of each point to its own primitive."""
        Tm = link_transforms[:, self.primitive_links] @ self._prim_origins  # (B, M, 4, 4)
        T = torch.gather(Tm, 1, primitives[..., None, None].expand(-1, -1, 4, 4))  # (B, K, 4, 4)
        R, t = T[..., :3, :3], T[..., :3, 3]
        local = ((points - t)[..., None, :] @ R)[..., 0, :]  # Rᵀ(p − t), (B, K, 3)
        b, k = primitives.shape
        flat = primitives.reshape(-1)
        planes = None if self._prim_planes is None else self._prim_planes[flat]
        d = local_signed_distance(self._prim_kinds[flat], self._prim_dims[flat], local.reshape(-1, 1, 3), planes)
        return d.reshape(b, k)

    def keypoint_link(self, keypoint: str) -> str | None:
        return self.link_names[int(self._kp_links[self.keypoint_names.index(keypoint)])]

    def keypoint_distances(self, state: HandState) -> Tensor:
        """(B, K) signed distance of each keypoint to the primitives of its own link (inf: none).

        Links joined by fixed joints count as one rigid body (:attr:`link_bodies`).
        """
        d = self.primitive_distances(state.keypoints, state.link_transforms)  # (B, M, K)
        body = torch.as_tensor(self.link_bodies, dtype=torch.long, device=self.device)
        own = body[self.primitive_links][:, None] == body[self._kp_links][None, :]  # (M, K)
        return torch.where(own, d, torch.full_like(d, float("inf"))).min(dim=1).values

    def signed_distance(self, state: HandState, points: Tensor) -> Tensor:
        if points.ndim == 2:
            points = points[None].expand(state.batch_size, -1, -1)
        return self.primitive_distances(points, state.link_transforms).min(dim=1).values
