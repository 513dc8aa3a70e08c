"""Penetration depth, contact coverage and contact error (cmt_core.metrics)."""

from __future__ import annotations

import math

import pytest
import torch
import trimesh

from cmt_core.hands.model import HandModel, HandState, PalmFrame
from cmt_core.metrics import (
    contact_coverage,
    contact_error,
    evaluate_grasps,
    grasp_ok,
    hand_in_object_depth,
    object_in_hand_depth,
    parts_in_contact,
)
from cmt_core.objects import ObjectCloud
from cmt_core.parts import NUM_PARTS

BOX = (0.10, 0.06, 0.04)


def fibonacci_sphere(n: int) -> torch.Tensor:
    i = torch.arange(n, dtype=torch.float32) + 0.5
    phi = torch.arccos(1 - 2 * i / n)
    th = math.pi * (1 + 5**0.5) * i
    return torch.stack([torch.cos(th) * torch.sin(phi), torch.sin(th) * torch.sin(phi), torch.cos(phi)], 1)


class SphereHand(HandModel):
    """A test hand: one sphere per part, rigidly attached to the root (no joints)."""

    def __init__(self, centres: list[tuple[float, float, float]], radius: float, parts: list[int], points_per_part=600):
        self.name, self.backend = "spheres", "test"
        self.joint_names = []
        self.joint_limits = torch.zeros(2, 0)
        self.open_joints = torch.zeros(0)
        self.keypoint_names, self.fingertip_names = [], []
        self.fingertip_parts = torch.zeros(0, dtype=torch.long)
        self.palm = PalmFrame((0, 0, 0), (0, 0, 1), (1, 0, 0))
        self.device, self.dtype = torch.device("cpu"), torch.float32
        self.centres = torch.tensor(centres)
        self.radius = radius
        unit = fibonacci_sphere(points_per_part)
        self.local_points = torch.cat([c + radius * unit for c in self.centres])
        self.local_normals = unit.repeat(len(centres), 1)
        self.surface_parts = torch.tensor(parts).repeat_interleave(points_per_part)

    def forward(self, pose: torch.Tensor) -> HandState:
        t, r, _ = self.split_pose(pose)
        pts = self.local_points @ r.transpose(1, 2) + t[:, None]
        centres = self.centres @ r.transpose(1, 2) + t[:, None]
        part_centres = torch.zeros(pose.shape[0], NUM_PARTS, 3)
        part_centres[:, self.surface_parts.unique()] = centres
        return HandState(
            pose=pose,
            root_transform=self.root_transform(pose),
            surface_points=pts,
            surface_normals=self.local_normals @ r.transpose(1, 2),
            keypoints=torch.zeros(pose.shape[0], 0, 3),
            fingertips=torch.zeros(pose.shape[0], 0, 3),
            part_centres=part_centres,
            extras={"centres": centres},
        )

    def signed_distance(self, state: HandState, points: torch.Tensor) -> torch.Tensor:
        pts = points if points.ndim == 3 else points.unsqueeze(0).expand(state.batch_size, -1, -1)
        d = (pts[:, :, None, :] - state.extras["centres"][:, None]).norm(dim=-1) - self.radius
        return d.min(dim=-1).values


@pytest.fixture(scope="module")
def box() -> ObjectCloud:
    return ObjectCloud.from_mesh(trimesh.creation.box(BOX), 2048, seed=0)


def hand_at(heights: list[float], radius: float = 0.01):
    """One fingertip sphere above the box's top face (z = 0.02), one pose per height of its centre."""
    hand = SphereHand([(0.0, 0.0, 0.0)], radius, [3])
    pose = hand.make_pose(translation=torch.tensor([[0.0, 0.0, h] for h in heights]))
    return hand, hand.forward(pose)


def test_penetration_depths(box):
    # sphere bottoms at 5 mm inside the box, touching it, and 1 cm above it
    hand, state = hand_at([0.02 + 0.01 - 0.005, 0.03, 0.04])
    inside = hand_in_object_depth(state.surface_points, box.sdf()) * 1000
    assert inside.tolist() == pytest.approx([5.0, 0.0, 0.0], abs=0.05)
    # the object points inside the sphere reach at most 5 mm deep (they are samples)
    obj = object_in_hand_depth(hand, state, box.points) * 1000
    assert 3.0 < float(obj[0]) <= 5.0 + 1e-3 and obj[1:].tolist() == pytest.approx([0.0, 0.0], abs=1e-3)
    exact = object_in_hand_depth(hand, state, torch.tensor([[0.0, 0.0, 0.02]])) * 1000
    assert float(exact[0]) == pytest.approx(5.0, abs=1e-3)


def test_coverage_of_a_touching_sphere_is_its_2mm_cap(box):
    hand, state = hand_at([0.03, 0.05])
    cov = contact_coverage(state.surface_points, box.sdf())
    # points of a sphere within 2 mm of a tangent plane: a cap of height 2 mm, h/(2r) = 0.1
    assert float(cov[0]) == pytest.approx(0.1, abs=0.01)
    assert float(cov[1]) == 0.0
    # restricted to the hand points of another part: no points, coverage 0
    assert float(contact_coverage(state.surface_points, box.sdf(), mask=torch.zeros(600, dtype=torch.bool))[0]) == 0


def test_contact_error_kinds():
    a = torch.tensor([[0.0, 0.0, 1.0, 1.0], [0.2, 0.4, 0.6, 0.8]])
    b = torch.tensor([0.0, 0.0, 1.0, 1.0])
    assert contact_error(a, b).tolist() == pytest.approx([0.0, math.sqrt((0.04 + 0.16 + 0.16 + 0.04) / 4)])
    assert contact_error(a, b, kind="l2")[1] == pytest.approx(math.sqrt(0.4))
    assert contact_error(a, b, kind="mse")[1] == pytest.approx(0.1)
    assert contact_error(torch.zeros(1, 9), torch.ones(1, 9)).item() == pytest.approx(1.0)
    with pytest.raises(ValueError, match="rms"):
        contact_error(a, b, kind="linf")


def test_evaluate_grasps_gathers_everything(box):
    from cmt_core.maps import maps_from_hand

    hand, state = hand_at([0.029, 0.05])
    maps = maps_from_hand(hand, state, box.points, box.normals)
    m = evaluate_grasps(hand, state, box.points, box.sdf(), contact=maps.contact, reference_contact=maps.contact[0])
    assert m.penetration_mm.shape == (2,) and m.coverage.shape == (2,)
    assert float(m.hand_in_object_mm[0]) == pytest.approx(1.0, abs=0.05)
    assert float(m.max_penetration_mm[0]) >= float(m.penetration_mm[0])
    assert float(m.contact_error[0]) == 0 and float(m.contact_error[1]) > 0.01
    rows = m.to_dicts()
    assert len(rows) == 2
    assert set(rows[0]) == {"penetration_mm", "hand_in_object_mm", "max_penetration_mm", "coverage", "contact_error",
                            "contact_parts"}
    assert rows[0]["max_penetration_mm"] == pytest.approx(max(rows[0]["penetration_mm"], rows[0]["hand_in_object_mm"]))
    assert [r["contact_parts"] for r in rows] == [1, 0]


def two_fingers(parts: list[int], second_z: float = 0.0):
    """Two 1 cm spheres 6 cm apart over the box's top face (z = 0.02), labelled ``parts``."""
    return SphereHand([(-0.03, 0.0, 0.0), (0.03, 0.0, second_z)], 0.01, parts, points_per_part=300)


@pytest.mark.parametrize(("parts", "second_z", "height", "expected"), [
    ([3, 15], 0.0, 0.031, 2),    # both 1 mm above the surface
    ([3, 15], 0.0, 0.0315, 2),   # 1.5 mm: still within 2 mm
    ([3, 15], 0.0, 0.033, 0),    # 3 mm above: hovering
    ([3, 15], 0.02, 0.031, 1),   # the second finger 2 cm higher
    ([3, 15], 0.0, 0.025, 2),    # penetrating counts as touching
])
def test_parts_in_contact(box, parts, second_z, height, expected):
    hand = two_fingers(parts, second_z)
    state = hand.forward(hand.make_pose(translation=torch.tensor([[0.0, 0.0, height]])))
    assert parts_in_contact(state.surface_points, hand.surface_parts, box.sdf()).tolist() == [expected]


def test_grasp_ok_needs_contact_as_well_as_low_penetration():
    assert grasp_ok(1.0, 2)
    assert not grasp_ok(1.0, 1)  # one part touching: no grasp
    assert not grasp_ok(0.0, 0)  # hovering beside the object penetrates nothing
    assert not grasp_ok(5.5, 5)  # too deep
    assert not grasp_ok(float("nan"), 5)
    assert not grasp_ok(1.0, None)
    # where a simulator ran, its verdict is the contact test
    assert grasp_ok(1.0, 0, sim_success=True)
    assert not grasp_ok(1.0, 5, sim_success=False)
    assert not grasp_ok(6.0, 5, sim_success=True)
    assert grasp_ok(4.0, 3, max_penetration_mm=5.0, min_contact_parts=3)
    assert not grasp_ok(4.0, 2, min_contact_parts=3)


def test_hovering_grasp_is_not_ok_touching_one_is(box):
    hand = two_fingers([3, 15])
    state = hand.forward(hand.make_pose(translation=torch.tensor([[0.0, 0.0, 0.031], [0.0, 0.0, 0.045]])))
    rows = evaluate_grasps(hand, state, box.points, box.sdf()).to_dicts()
    assert all(r["penetration_mm"] <= 5.0 for r in rows)
    assert [grasp_ok(r["penetration_mm"], r["contact_parts"]) for r in rows] == [True, False]
