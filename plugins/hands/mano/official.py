"""``mano-official``: the real MANO model (the user's own ``MANO_RIGHT.pkl``), in cmt's terms.

MANO's formula (Romero, Tzionas & Black, "Embodied Hands", SIGGRAPH Asia 2017), for shape
β and joint rotations R_1..R_15 (axis-angle in the pose, Rodrigues):

    v_shaped = v_template + shapedirs · β
    J        = J_regressor · v_shaped                                    (16 joints)
    v_posed  = v_shaped + posedirs · vec(R_1 − I, …, R_15 − I)           (pose blend shapes)
    G_i      = G_parent(i) · [R_i | J_i − J_parent(i)],   G_0 = [R_root | J_0]
    v        = Σ_k w_vk · (G_k · [I | −J_k]) · v_posed                   (linear blend skinning)

cmt's root is the wrist: world = R_root (v − J_0) + t, i.e. MANO's ``transl`` is
``t − J_0`` (:meth:`~.common.ManoHandMixin.to_mano_params`). Betas are fixed at load time.

Surface points are the 778 vertices (or a farthest-point subset), with area-weighted vertex
normals from the faces; parts are the argmax of the skinning weights (MANO joint i = cmt
part i). Penetration uses per-part primitives fitted at rest (:mod:`.proxies`), moved with
the joint transforms. Keypoints are the 16 posed joints and the fingertip vertices.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Sequence

import numpy as np
import torch
from torch import Tensor

from cmt_core.errors import DescriptionError
from cmt_core.hands.model import HandModel, HandState, PalmFrame
from cmt_core.hands.primitives import farthest_point_indices, local_signed_distance, primitives_to_tensors
from cmt_core.parts import NUM_PARTS
from cmt_core.rotations import axis_angle_to_matrix

from .common import ManoHandMixin
from .model_file import read_mano_file
from .proxies import fit_part_proxies
from .skeleton import (
    FINGERS,
    FINGER_JOINTS,
    FINGERTIP_NAMES,
    FINGERTIP_PARTS,
    KEYPOINT_NAMES,
    MANO_JOINT_NAMES,
    chain_transforms,
    palm_normal,
)

logger = logging.getLogger("cmt.hands.mano")

#: fingertip vertices of the official MANO mesh (the ids smplx and GRAB use), MANO finger order
TIP_VERTEX_IDS: dict[str, int] = {"index": 320, "middle": 443, "little": 671, "ring": 554, "thumb": 744}


def vertex_normals(verts: Tensor, faces: Tensor) -> Tensor:
    """(B, V, 3) vertices, (F, 3) faces → (B, V, 3) unit area-weighted vertex normals."""
    v0, v1, v2 = verts[:, faces[:, 0]], verts[:, faces[:, 1]], verts[:, faces[:, 2]]
    fn = torch.cross(v1 - v0, v2 - v0, dim=-1)
    n = torch.zeros_like(verts)
    for k in range(3):
        n = n.index_add(1, faces[:, k], fn)
    return torch.nn.functional.normalize(n, dim=-1, eps=1e-12)


class ManoOfficialHand(ManoHandMixin, HandModel):
    """The official MANO right hand from a model file (loaded without chumpy).

    Parameters: ``model_path`` (MANO_RIGHT.pkl), ``betas`` (≤ S shape coefficients, S = 10
    in the official file), ``device``, ``dtype``, ``surface_points`` (None: all 778
    vertices; fewer: a farthest-point subset), ``name``.
    """

    backend = "mano-official"

    def __init__(
        self,
        model_path: str | Path,
        *,
        betas: Sequence[float] | None = None,
        device: str | torch.device = "cpu",
        dtype: torch.dtype = torch.float32,
        surface_points: int | None = None,
        name: str = "mano",
    ):
        self._place(name, device, dtype)
        data = read_mano_file(model_path)
        self.model_path = str(data.path)
        path = data.path

        n_shape = data.shapedirs.shape[2]
        b = np.zeros(n_shape)
        if betas is not None:
            arr = np.asarray(betas, dtype=np.float64).reshape(-1)
            if arr.size > n_shape or not np.all(np.isfinite(arr)):
                raise ValueError(f"mano: betas must be ≤ {n_shape} finite values (the file's shapedirs), got {arr.tolist()}")
            b[: arr.size] = arr
        v_shaped = data.v_template + np.einsum("vcs,s->vc", data.shapedirs, b)
        J = data.J_regressor @ v_shaped  # (16, 3)
        if (J[4] - J[0])[0] > 0:
            raise DescriptionError(
                f"MANO model file {path}: its fingers point along +x, as in MANO_LEFT.pkl; cmt's 'mano' "
                "hand is the right hand: pass MANO_RIGHT.pkl (mirror left-hand data instead)"
            )
        tips = v_shaped[[TIP_VERTEX_IDS[f] for f in FINGERS]]
        parts = data.weights.argmax(axis=1)
        for f in FINGERS:
            vid, distal = TIP_VERTEX_IDS[f], FINGER_JOINTS[f][2]
            if parts[vid] != distal:
                logger.warning(
                    "mano: fingertip vertex %d of the %s finger is skinned mostly to %s, not %s; "
                    "is %s the official MANO_RIGHT.pkl?", vid, f, MANO_JOINT_NAMES[parts[vid]], MANO_JOINT_NAMES[distal], path,
                )

        faces = data.faces
        unused = np.setdiff1d(np.arange(v_shaped.shape[0]), faces)
        if unused.size:
            logger.warning("mano: %d vertices of %s are in no face; their normals are zero", unused.size, path)
        c = v_shaped.mean(axis=0)
        v0, v1, v2 = (v_shaped[faces[:, k]] - c for k in range(3))
        if np.einsum("fi,fi->", v0, np.cross(v1, v2)) < 0:  # inward winding: flip it
            faces = faces[:, [0, 2, 1]]

        kw = dict(dtype=dtype, device=self.device)
        self._set_joints(b, J, tips)
        self.keypoint_names = list(KEYPOINT_NAMES)
        self.fingertip_names = list(FINGERTIP_NAMES)
        self.fingertip_parts = torch.tensor(FINGERTIP_PARTS, dtype=torch.long, device=self.device)
        # keypoints: the 16 joints (joint i lies on part i), then the five tips
        self.keypoint_parts = torch.cat(
            [torch.arange(16, dtype=torch.long, device=self.device), self.fingertip_parts]
        )
        self.wrist_rest = torch.as_tensor(J[0], **kw)

        self._v_shaped = torch.as_tensor(v_shaped, **kw)
        self._rest_joints = torch.as_tensor(J, **kw)
        self._posedirs = torch.as_tensor(data.posedirs.reshape(-1, data.posedirs.shape[2]).T.copy(), **kw)  # (135, V*3)
        self._weights = torch.as_tensor(data.weights, **kw)
        self._faces = torch.as_tensor(faces, dtype=torch.long, device=self.device)
        self._tip_vertices = torch.tensor([TIP_VERTEX_IDS[f] for f in FINGERS], dtype=torch.long, device=self.device)
        self.vertex_parts = torch.as_tensor(parts, dtype=torch.long, device=self.device)
        if data.hands_components is not None:
            self._pca_components = torch.as_tensor(data.hands_components, **kw)
            self._pca_mean = torch.as_tensor(data.hands_mean, **kw)

        n_vert = v_shaped.shape[0]
        if surface_points is None or surface_points == n_vert:
            idx = np.arange(n_vert)
        elif 0 < surface_points < n_vert:
            idx = np.sort(farthest_point_indices(v_shaped, surface_points))
        else:
            raise ValueError(f"mano-official: surface_points must be in [1, {n_vert}] (the mesh's vertices), got {surface_points}")
        self._surface_index = torch.as_tensor(idx, dtype=torch.long, device=self.device)
        self.surface_parts = self.vertex_parts[self._surface_index]
        onehot = torch.nn.functional.one_hot(self.surface_parts, NUM_PARTS).to(dtype).T
        self._part_average = onehot / onehot.sum(-1, keepdim=True).clamp_min(1)

        # palm frame (root frame = model frame shifted to the wrist)
        n = palm_normal(J)
        f = J[4] - J[0]
        f = f - n * (f @ n)
        f /= np.linalg.norm(f)
        palm_pts = v_shaped[parts == 0] - J[0]
        centre = palm_pts.mean(axis=0)
        centre = centre + n * np.percentile((palm_pts - centre) @ n, 95)
        self.palm = PalmFrame(tuple(centre.tolist()), tuple(n.tolist()), tuple(f.tolist()))

        # collision proxies, one per part, in the joint frames
        self.primitives = fit_part_proxies(v_shaped, parts, J)
        prim = primitives_to_tensors(self.primitives, {n_: i for i, n_ in enumerate(MANO_JOINT_NAMES)})
        self._prim_kinds = prim["kinds"].to(self.device)
        self._prim_dims = prim["dims"].to(**kw)
        self._prim_origins = prim["origins"].to(**kw)
        self._prim_links = prim["links"].to(self.device)

    # ------------------------------------------------------------------ forward
    def joint_transforms(self, pose: Tensor) -> tuple[Tensor, Tensor]:
        """(B, 9 + 45) → world joint frames (B, 16, 4, 4) and joint rotations (B, 15, 3, 3)."""
        t, r, q = self.split_pose(pose)
        rot = axis_angle_to_matrix(q.reshape(-1, 15, 3))
        # the root pose maps the model frame's wrist (at wrist_rest) to t
        G = chain_transforms(rot, self._rest_joints, r, t - (r @ self.wrist_rest[:, None])[..., 0])
        return G, rot

    def vertices(self, pose: Tensor) -> tuple[Tensor, Tensor]:
        """(B, 9 + 45) → posed vertices (B, 778, 3) in the world and joint frames (B, 16, 4, 4)."""
        G, rot = self.joint_transforms(pose)
        b = pose.shape[0]
        eye = torch.eye(3, dtype=rot.dtype, device=rot.device)
        feat = (rot - eye).reshape(b, -1)  # (B, 135)
        v_posed = self._v_shaped + (feat @ self._posedirs).reshape(b, -1, 3)
        R, tr = G[..., :3, :3], G[..., :3, 3]
        A_t = tr - (R @ self._rest_joints[None, :, :, None])[..., 0]  # G_k [I | −J_k]
        Tv_R = torch.einsum("vk,bkij->bvij", self._weights, R)
        Tv_t = torch.einsum("vk,bki->bvi", self._weights, A_t)
        return (Tv_R @ v_posed[..., None])[..., 0] + Tv_t, G

    def forward(self, pose: Tensor) -> HandState:
        if pose.ndim != 2 or pose.shape[1] != self.pose_dim:
            raise ValueError(f"{self.name}: pose must have shape (B, {self.pose_dim}), got {tuple(pose.shape)}")
        verts, G = self.vertices(pose)
        normals = vertex_normals(verts, self._faces)
        pts = verts[:, self._surface_index]
        joints = G[..., :3, 3]
        keypoints = torch.cat([joints, verts[:, self._tip_vertices]], dim=1)
        return HandState(
            pose=pose,
            root_transform=self.root_transform(pose),
            surface_points=pts,
            surface_normals=normals[:, self._surface_index],
            keypoints=keypoints,
            fingertips=keypoints[:, 16:],
            part_centres=torch.einsum("jp,bpc->bjc", self._part_average, pts),
            link_transforms=G,
            extras={"vertices": verts, "vertex_normals": normals, "joints": joints},
        )

    # ------------------------------------------------------------------ penetration
    def signed_distance(self, state: HandState, points: Tensor) -> Tensor:
        """Signed distance to the fitted part primitives (see :mod:`.proxies`): (B, N)."""
        if points.ndim == 2:
            points = points[None].expand(state.batch_size, -1, -1)
        Tm = state.link_transforms[:, self._prim_links] @ self._prim_origins  # (B, M, 4, 4)
        R, t = Tm[..., :3, :3], Tm[..., :3, 3]
        local = (points[:, None, :, :] - t[:, :, None, :]) @ R
        return local_signed_distance(self._prim_kinds, self._prim_dims, local).min(dim=1).values

    @property
    def faces(self) -> Tensor:
        """(F, 3) triangles of the mesh (``state.extras['vertices']``)."""
        return self._faces

    def describe(self) -> dict:
        out = super().describe()
        out["model_path"] = self.model_path
        out["betas"] = self.betas.cpu().tolist()
        out["pca"] = self.has_pca
        return out

