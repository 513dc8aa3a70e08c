"""Frame alignment of targets to the template: the estimate, the transforms, the pipeline."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from cmt_core.data.categories import generate
from cmt_core.diffusion import CascadedTransferModel, ModelConfig
from cmt_core.objects.align import (
    icp,
    AlignmentError,
    check_rigid,
    estimate_alignment,
    invert_rigid,
    load_alignment_file,
    transform_poses,
)
from cmt_core.objects.cloud import ObjectCloud
from cmt_core.plugins import build_registry
from cmt_core.testing import random_pose
from cmt_core.transfer import TransferConfig, TransferPipeline
from cmt_core.transfer.assets import template_grasp_file
from cmt_core.transfer.demo import DEMO_TASK

HANDS = build_registry().hand_names()


def rigid(seed: int) -> np.ndarray:
    """A random rotation and a translation of up to ~0.5 m."""
    m = np.eye(4)
    m[:3, :3] = Rotation.random(random_state=seed).as_matrix()
    m[:3, 3] = np.random.default_rng(seed).normal(size=3) * 0.3
    return m


def angle_deg(r: np.ndarray) -> float:
    return float(np.degrees(Rotation.from_matrix(r).magnitude()))


@pytest.fixture(scope="module")
def mugs():
    template = ObjectCloud.from_mesh(generate("mug", seed=0).mesh, 1024, seed=0)
    target = ObjectCloud.from_mesh(generate("mug", seed=7).mesh, 1024, seed=0)
    return template, target


def test_canonical_target_keeps_its_frame(mugs):
    template, target = mugs
    al = estimate_alignment(template.points, target.points)
    assert al.method == "identity" and al.is_identity
    assert 0 < al.relative_residual < 0.3 and not al.poor


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_random_rigid_transform_is_undone(mugs, seed):
    """A novel mug moved anywhere comes back to the template's frame: handle where the
    template has it (no symmetric ambiguity for a mug), centre on the template's."""
    template, target = mugs
    m = rigid(seed)
    al = estimate_alignment(template.points, target.transformed(m).points)
    back = al.matrix @ m  # identity when the alignment undoes m
    assert angle_deg(back[:3, :3]) < 10.0
    assert np.linalg.norm(back[:3, 3]) < 0.005
    assert al.method == "auto" and not al.poor


def test_icp_undoes_a_small_rigid_motion(mugs):
    """Both pairings recover a rotation of 0.1 rad and a 1 cm shift of a cloud onto itself;
    without translation the fit turns about the origin only."""
    src = mugs[0].points[:400].double()
    src = src - src.mean(0)
    R = torch.as_tensor(Rotation.from_rotvec([0.0, 0.06, 0.08]).as_matrix())
    t = torch.tensor([0.01, -0.005, 0.002], dtype=torch.float64)
    dst = src @ R.T + t
    for symmetric in (True, False):
        r, tt = icp(src, dst, iterations=40, symmetric=symmetric)
        assert torch.allclose(r, R, atol=1e-6) and torch.allclose(tt, t, atol=1e-6)
    r, tt = icp(src, src @ R.T, iterations=40, symmetric=False, translation=False, tolerance=1e-9)
    assert torch.allclose(r, R, atol=1e-6) and torch.equal(tt, torch.zeros(3, dtype=torch.float64))


def test_transformed_cloud_moves_points_normals_and_mesh(mugs):
    _, target = mugs
    m = rigid(3)
    moved = target.transformed(m)
    r, t = torch.as_tensor(m[:3, :3]).float(), torch.as_tensor(m[:3, 3]).float()
    assert torch.allclose(moved.points, target.points @ r.T + t, atol=1e-5)
    assert torch.allclose(moved.normals, target.normals @ r.T, atol=1e-5)
    assert np.allclose(moved.mesh.vertices, np.asarray(target.mesh.vertices) @ m[:3, :3].T + m[:3, 3], atol=1e-9)
    assert np.isclose(moved.mesh.volume, target.mesh.volume)  # rigid: nothing scaled or mirrored
    assert moved.points.data_ptr() != target.points.data_ptr()


@pytest.mark.parametrize("hand_name", HANDS)
def test_transformed_pose_moves_the_whole_hand_rigidly(hand_name):
    hand = build_registry().load_hand(hand_name)
    pose = random_pose(hand, 3, seed=0)
    m = rigid(4)
    moved = transform_poses(pose, m)
    before = hand.forward(pose).surface_points
    after = hand.forward(moved).surface_points
    r, t = torch.as_tensor(m[:3, :3], dtype=before.dtype), torch.as_tensor(m[:3, 3], dtype=before.dtype)
    assert torch.allclose(after, before @ r.T + t, atol=1e-5)
    assert torch.equal(moved[:, 9:], pose[:, 9:])  # joints untouched
    assert torch.allclose(transform_poses(moved, invert_rigid(m)), pose, atol=1e-5)


def test_given_transforms_are_checked(tmp_path):
    assert np.allclose(check_rigid(rigid(0)), rigid(0))
    scaled = rigid(0)
    scaled[:3, :3] *= 2
    with pytest.raises(AlignmentError, match="not a rigid transform"):
        check_rigid(scaled)
    mirrored = np.diag([-1.0, 1.0, 1.0, 1.0])
    with pytest.raises(AlignmentError, match="not a rigid transform"):
        check_rigid(mirrored)
    with pytest.raises(AlignmentError, match="4x4"):
        check_rigid(np.eye(3))
    path = tmp_path / "align.txt"
    np.savetxt(path, rigid(1))
    assert np.allclose(load_alignment_file(path), rigid(1))
    (tmp_path / "bad.txt").write_text("1 2 3\n")
    with pytest.raises(AlignmentError):
        load_alignment_file(tmp_path / "bad.txt")
    with pytest.raises(AlignmentError, match="does not exist"):
        load_alignment_file(tmp_path / "missing.txt")


@pytest.fixture(scope="module")
def pipe():
    torch.manual_seed(0)
    config = TransferConfig(num_points=256).with_recovery(steps=10, restarts=1)
    return TransferPipeline(CascadedTransferModel(ModelConfig.tiny()), config=config)


def test_pipeline_returns_grasps_in_the_moved_frame(pipe):
    """Transferring onto a moved mug and giving the pipeline the transform back gives the
    unmoved mug's grasps, moved: the model and recovery run in the template's frame, the
    grasps and direction maps are returned in the target's."""
    mesh = generate("mug", seed=7).mesh
    m = rigid(5)
    moved = mesh.copy()
    moved.apply_transform(m)
    template = template_grasp_file("shadowhand")
    plain = pipe.run(template, mesh, DEMO_TASK, num=2, align="none")
    back = pipe.run(template, moved, DEMO_TASK, num=2, align=invert_rigid(m))
    assert back.alignment["method"] == "given"
    hand = plain.hand
    a = hand.forward(plain.poses).surface_points
    b = hand.forward(back.poses).surface_points
    r, t = torch.as_tensor(m[:3, :3], dtype=a.dtype), torch.as_tensor(m[:3, 3], dtype=a.dtype)
    assert torch.allclose(b, a @ r.T + t, atol=2e-3)  # float32 points resampled in the moved frame
    assert np.allclose(back.maps["direction"], plain.maps["direction"] @ m[:3, :3].T, atol=2e-3)
    centre = back.target.points.max(0).values / 2 + back.target.points.min(0).values / 2
    assert torch.allclose(centre.double(), torch.as_tensor(moved.bounds.mean(0)), atol=0.005)  # the moved frame


def test_pipeline_auto_alignment_is_recorded(pipe, tmp_path):
    mesh = generate("mug", seed=7).mesh
    m = rigid(6)
    mesh.apply_transform(m)
    result = pipe.run(template_grasp_file("shadowhand"), mesh, DEMO_TASK, num=1)
    al = result.alignment
    assert al["method"] == "auto"
    assert angle_deg((np.asarray(al["matrix"]) @ m)[:3, :3]) < 10.0
    assert result.summary()["alignment"] == al
    gs_path, _ = result.save(tmp_path / "g.json")
    import json

    assert json.loads(gs_path.read_text())["transfer"]["alignment"]["method"] == "auto"
