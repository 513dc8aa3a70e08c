"""What both MANO backends offer beyond :class:`~cmt_core.hands.model.HandModel`.

- conversion between cmt poses and MANO's own parameters (``global_orient``, ``transl``,
  ``hand_pose``), which rotate about the wrist joint ``J_0`` of the MANO model frame;
- the optional PCA pose space of the official file (``hands_components``, ``hands_mean``).
"""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor

from cmt_core.errors import CmtError
from cmt_core.rotations import axis_angle_to_matrix, matrix_to_quaternion

from .skeleton import JOINT_NAMES, joint_limits, open_joint_values


def matrix_to_axis_angle(m: Tensor) -> Tensor:
    """(..., 3, 3) rotation → (..., 3) axis-angle with angle in [0, π]."""
    q = matrix_to_quaternion(m)  # w ≥ 0
    v = q[..., 1:]
    s = v.norm(dim=-1, keepdim=True)
    angle = 2 * torch.atan2(s, q[..., :1])
    # angle / sin(angle/2) → 2 as the angle → 0
    scale = torch.where(s > 1e-8, angle / s.clamp_min(1e-12), torch.full_like(s, 2.0))
    return v * scale


class ManoHandMixin:
    """Shared API of ``mano-official`` and ``mano-builtin`` (mixed into a HandModel).

    Subclasses set ``wrist_rest`` (3,): the wrist joint J_0 at rest in MANO's model frame
    (metres), and ``_pca_components`` (45, 45) / ``_pca_mean`` (45,) or None.
    """

    wrist_rest: Tensor
    _pca_components: Tensor | None = None
    _pca_mean: Tensor | None = None

    # --------------------------------------------------------------- set-up
    def _place(self, name: str, device: str | torch.device, dtype: torch.dtype) -> None:
        """Name, device and dtype, first in both constructors (CUDA only where there is one)."""
        self.name = name
        self.device = torch.device(device)
        if self.device.type == "cuda" and not torch.cuda.is_available():
            raise RuntimeError("device='cuda' requested but no CUDA device is available; use device='cpu'")
        self.dtype = dtype

    def _set_joints(self, betas: np.ndarray, rest_joints: np.ndarray, tips: np.ndarray) -> None:
        """The shape coefficients and MANO's 45 joints: names, limits and the open pose, which
        follow from the rest joints (16, 3) and fingertips (5, 3) of the model frame (metres)."""
        kw = dict(dtype=self.dtype, device=self.device)
        self.betas = torch.as_tensor(betas, **kw)
        self.joint_names = list(JOINT_NAMES)
        self.joint_limits = torch.as_tensor(joint_limits(rest_joints, tips), **kw)
        self.open_joints = self.clamp_joints(torch.as_tensor(open_joint_values(rest_joints, tips), **kw))

    # --------------------------------------------------------------- MANO parameters
    def from_mano_params(
        self, hand_pose: Tensor, global_orient: Tensor | None = None, transl: Tensor | None = None
    ) -> Tensor:
        """MANO's (B, 45) ``hand_pose``, (B, 3) ``global_orient``, (B, 3) ``transl`` → (B, 9 + 45).

        MANO places vertices at ``R (v − J_0) + J_0 + transl``; cmt's root is the wrist,
        so the root translation is ``J_0 + transl``. ``hand_pose`` is the full axis-angle
        pose (apply :meth:`pca_to_pose` first for PCA coefficients).
        """
        hand_pose = torch.as_tensor(hand_pose, dtype=self.dtype, device=self.device)
        if hand_pose.ndim != 2 or hand_pose.shape[1] != 45:
            raise ValueError(f"hand_pose must have shape (B, 45), got {tuple(hand_pose.shape)}")
        b = hand_pose.shape[0]
        kw = dict(dtype=self.dtype, device=self.device)
        go = torch.zeros(b, 3, **kw) if global_orient is None else torch.as_tensor(global_orient, **kw).reshape(b, 3)
        tr = torch.zeros(b, 3, **kw) if transl is None else torch.as_tensor(transl, **kw).reshape(b, 3)
        return self.make_pose(translation=tr + self.wrist_rest, rotation=axis_angle_to_matrix(go), joints=hand_pose)

    def to_mano_params(self, pose: Tensor) -> dict[str, Tensor]:
        """(B, 9 + 45) cmt pose → ``{"global_orient": (B, 3), "transl": (B, 3), "hand_pose": (B, 45)}``."""
        t, r, q = self.split_pose(pose)
        return {"global_orient": matrix_to_axis_angle(r), "transl": t - self.wrist_rest, "hand_pose": q}

    # ------------------------------------------------------------------------- PCA
    @property
    def has_pca(self) -> bool:
        return self._pca_components is not None

    def _require_pca(self) -> None:
        if self._pca_components is None:
            raise CmtError(
                f"{self.name} ({self.backend}): no PCA pose space; it comes from the official "
                "MANO_RIGHT.pkl (hands_components). Load the hand with model_path=... or set "
                "CMT_MANO_MODEL, or pass full 45-D axis-angle joint values instead."
            )

    def pca_to_pose(self, coeffs: Tensor, add_mean: bool = True) -> Tensor:
        """(B, ncomps) PCA coefficients → (B, 45) joint values (MANO's ``hand_pose``).

        ``coeffs @ hands_components[:ncomps]`` (+ ``hands_mean`` unless ``add_mean`` is
        False, MANO's ``flat_hand_mean``), exactly as the official model computes it.
        """
        self._require_pca()
        coeffs = torch.as_tensor(coeffs, dtype=self.dtype, device=self.device)
        if coeffs.ndim != 2 or not 1 <= coeffs.shape[1] <= 45:
            raise ValueError(f"PCA coefficients must have shape (B, ncomps) with 1 ≤ ncomps ≤ 45, got {tuple(coeffs.shape)}")
        pose = coeffs @ self._pca_components[: coeffs.shape[1]]
        return pose + self._pca_mean if add_mean else pose

    def pose_to_pca(self, joints: Tensor, ncomps: int = 45, add_mean: bool = True) -> Tensor:
        """(B, 45) joint values → (B, ncomps) least-squares PCA coefficients (inverse of :meth:`pca_to_pose`)."""
        self._require_pca()
        joints = torch.as_tensor(joints, dtype=self.dtype, device=self.device)
        if add_mean:
            joints = joints - self._pca_mean
        comps = self._pca_components[:ncomps]  # (ncomps, 45)
        return joints @ torch.linalg.pinv(comps)
