"""Contract tests that every hand plugin must pass, shipped for third-party plugins.

A plugin's own test module subclasses :class:`HandContractTests`::

    from cmt_core.testing import HandContractTests

    class TestMyHand(HandContractTests):
        hand_name = "myhand"

cmt's own suite runs the same class over every registered hand. Tests skip by capability
(a hand without a URDF skips the URDF loader tests), never by name.

:mod:`cmt_core.testing.pinch` builds reference box pinches for checking simulators.
"""

from __future__ import annotations

import functools

import pytest
import torch

from ..hands.model import HandModel
from ..parts import NUM_PARTS
from ..plugins import build_registry


@functools.lru_cache(maxsize=None)
def load_registered_hand(name: str) -> HandModel:
    """Load a registered hand once per process (tests share it; do not mutate it)."""
    return build_registry().load_hand(name)


def random_joints(hand: HandModel, batch: int, generator: torch.Generator | None = None) -> torch.Tensor:
    """(B, D) joint values uniform within the hand's limits."""
    lo, hi = hand.joint_limits
    u = torch.rand(batch, hand.num_joints, generator=generator, dtype=hand.dtype).to(hand.device)
    return lo + (hi - lo) * u


def random_pose(hand: HandModel, batch: int, seed: int = 0) -> torch.Tensor:
    """(B, 9 + D) random root rotation, small translation, joints within limits."""
    from ..rotations import random_rotation_matrix

    g = torch.Generator().manual_seed(seed)
    rot = random_rotation_matrix(batch, generator=g, dtype=hand.dtype)
    trans = 0.1 * torch.randn(batch, 3, generator=g, dtype=hand.dtype)
    return hand.make_pose(trans, rot, random_joints(hand, batch, g))


class HandContractTests:
    """What cmt relies on from a hand. Set ``hand_name`` in the subclass."""

    hand_name: str | None = None

    @pytest.fixture(scope="class")
    @classmethod
    def hand(cls) -> HandModel:
        if cls.hand_name is None:
            pytest.skip("HandContractTests subclass without hand_name")
        return load_registered_hand(cls.hand_name)

    # ------------------------------------------------------------------ static data
    def test_joint_names_and_limits(self, hand):
        assert hand.num_joints == len(hand.joint_names) > 0
        assert len(set(hand.joint_names)) == hand.num_joints, "joint names must be unique"
        assert hand.joint_limits.shape == (2, hand.num_joints)
        assert torch.isfinite(hand.joint_limits).all()
        assert (hand.joint_limits[0] <= hand.joint_limits[1]).all()
        lo, hi = hand.joint_limits
        assert ((hand.open_joints >= lo - 1e-6) & (hand.open_joints <= hi + 1e-6)).all(), "open pose within limits"

    def test_part_labels(self, hand):
        parts = hand.surface_parts
        assert parts.dtype == torch.long and parts.ndim == 1 and parts.numel() == hand.num_surface_points
        assert int(parts.min()) >= 0 and int(parts.max()) < NUM_PARTS
        counts = torch.bincount(parts.cpu(), minlength=NUM_PARTS)
        assert counts[0] > 0, "every hand has a palm"
        present = counts > 0
        assert (counts[present] >= 3).all(), f"a present part has fewer than 3 points: {counts.tolist()}"
        assert hand.part_mask.cpu().tolist() == present.tolist()
        for p in hand.fingertip_parts.tolist():
            assert present[p], "each fingertip lies on a part with surface points"

    def test_keypoints_and_fingertips(self, hand):
        assert len(hand.keypoint_names) >= 1
        assert hand.keypoint_parts.shape == (len(hand.keypoint_names),)
        assert int(hand.keypoint_parts.max()) < NUM_PARTS
        assert len(hand.fingertip_names) >= 2, "a grasping hand has at least two fingertips"
        assert set(hand.fingertip_names) <= set(hand.keypoint_names)

    # ------------------------------------------------------------------ forward
    @pytest.mark.parametrize("batch", [1, 64])
    def test_forward_shapes_and_finite(self, hand, batch):
        pose = random_pose(hand, batch)
        state = hand.forward(pose)
        P, K, F = hand.num_surface_points, len(hand.keypoint_names), len(hand.fingertip_names)
        assert state.surface_points.shape == (batch, P, 3)
        assert state.surface_normals.shape == (batch, P, 3)
        assert state.keypoints.shape == (batch, K, 3)
        assert state.fingertips.shape == (batch, F, 3)
        assert state.part_centres.shape == (batch, NUM_PARTS, 3)
        assert state.root_transform.shape == (batch, 4, 4)
        for t in (state.surface_points, state.surface_normals, state.keypoints, state.part_centres):
            assert torch.isfinite(t).all()
        sd = hand.signed_distance(state, state.surface_points[:, :50] + 0.05)
        assert sd.shape == (batch, 50) and torch.isfinite(sd).all()

    def test_root_pose_is_rigid(self, hand):
        """Moving the root moves every point rigidly, and the joints alone set the shape."""
        joints = hand.open_joints[None]
        a = hand.forward(hand.make_pose(joints=joints)).surface_points[0]
        rot = torch.tensor([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]], dtype=hand.dtype, device=hand.device)
        t = torch.tensor([0.1, -0.2, 0.3], dtype=hand.dtype, device=hand.device)
        b = hand.forward(hand.make_pose(t[None], rot[None], joints)).surface_points[0]
        assert torch.allclose(b, a @ rot.T + t, atol=1e-5)

    def test_normals_unit_and_outward(self, hand):
        # open pose: random joint values may press links into each other
        state = hand.forward(hand.make_pose(batch_size=1))
        n = state.surface_normals
        assert torch.allclose(n.norm(dim=-1), torch.ones_like(n[..., 0]), atol=1e-4)
        # outward: the hand's own signed distance grows along the normal
        p = state.surface_points
        out = hand.signed_distance(state, p + 0.002 * n)
        inside = hand.signed_distance(state, p - 0.001 * n)
        share = (out > inside).float().mean().item()
        assert share > 0.95, f"only {share:.1%} of normals point outward"

    def test_surface_points_on_collision_surface(self, hand):
        state = hand.forward(hand.make_pose(batch_size=1))
        sd = hand.signed_distance(state, state.surface_points)
        assert (sd.abs() < 0.003).float().mean() > 0.95

    def test_fingertips_on_their_own_links(self, hand):
        """Each fingertip lies on the surface of the link that carries it, at any pose.

        Measured against its own link, not the whole hand: a tip pressed into the palm at a
        random pose is still on its own pad.
        """
        state = hand.forward(random_pose(hand, 8, seed=3))
        tips = [hand.keypoint_names.index(n) for n in hand.fingertip_names]
        sd = hand.keypoint_distances(state)[:, tips].abs().amax(dim=0)  # (F,)
        worst = int(sd.argmax())
        name, dist = hand.fingertip_names[worst], float(sd[worst])
        link = hand.keypoint_link(name) or "?"
        if dist == float("inf"):
            cause = (f"its collision in the URDF is only a mesh, and {link!r} is mapped to no part, so cmt fitted "
                     "no primitive to it: map it in [links] or run `cmt hands fit-primitives --urdf FILE`"
                     if link in hand.unmodelled_meshes else
                     "it has no collision geometry (a tip frame?): put the keypoint on the link that carries the pad")
            pytest.fail(f"fingertip {name!r} is on link {link!r}, which has no collision primitive: {cause}")
        assert dist < 0.003, (
            f"fingertip {name!r} lies {dist * 1000:.1f} mm from the collision surface of its own link {link!r}: "
            "the keypoint is off its link; move its xyz onto the link's surface (`cmt hands show NAME` prints "
            "link positions at the open pose)"
        )

    def test_palm_normal_points_out_of_the_hand(self, hand):
        """The palm frame's normal points away from the hand, and its centre is on the hand."""
        state = hand.forward(hand.make_pose(batch_size=1))
        kw = dict(dtype=hand.dtype, device=hand.device)
        c, n = torch.tensor(hand.palm.centre, **kw), torch.tensor(hand.palm.normal, **kw)
        root = state.root_transform[0]
        c, n = root[:3, :3] @ c + root[:3, 3], root[:3, :3] @ n
        sd = hand.signed_distance(state, torch.stack([c, c + 0.01 * n, c - 0.01 * n])[None])[0]
        assert sd[1] > sd[2], (
            f"the palm normal {hand.palm.normal} points into the hand (1 cm along it the hand's signed "
            f"distance is {sd[1] * 1000:.1f} mm, 1 cm against it {sd[2] * 1000:.1f} mm): flip [palm] normal"
        )
        assert sd[0].abs() < 0.02, (
            f"the palm centre {hand.palm.centre} lies {sd[0] * 1000:.1f} mm from the hand's surface: "
            "put [palm] centre on the palm's inner surface (root frame, open pose)"
        )

    def test_gradients_finite_and_nonzero(self, hand):
        pose = random_pose(hand, 3, seed=4).requires_grad_(True)
        state = hand.forward(pose)
        target = torch.randn_like(state.surface_points)
        loss = (state.surface_points * target).sum() + (state.keypoints**2).sum()
        loss = loss + hand.signed_distance(state, state.surface_points[:, :20] + 0.01).sum()
        loss.backward()
        g = pose.grad
        assert torch.isfinite(g).all()
        moved = (g.abs().sum(0) > 0)
        assert moved.all(), f"pose entries with zero gradient: {torch.nonzero(~moved).flatten().tolist()}"

    def test_part_centres_alone_match_forward(self, hand):
        pose = random_pose(hand, 3, seed=6).requires_grad_(True)
        full = hand.forward(pose).part_centres
        alone = hand.part_centres(pose)
        assert alone.shape == full.shape
        assert torch.allclose(alone, full, atol=1e-6)
        w = torch.randn_like(full)
        (g_full,) = torch.autograd.grad((full * w).sum(), pose)
        (g_alone,) = torch.autograd.grad((alone * w).sum(), pose)
        assert torch.allclose(g_alone, g_full, atol=1e-5, rtol=1e-4)

    def load_again(self, hand) -> HandModel:
        """A second, independent load of the same hand (override to pass load options)."""
        return build_registry().load_hand(hand.name)

    def test_deterministic_load(self, hand):
        again = self.load_again(hand)
        assert torch.equal(again.surface_parts.cpu(), hand.surface_parts.cpu())
        pose = random_pose(hand, 2, seed=5)
        assert torch.allclose(again.forward(pose).surface_points, hand.forward(pose).surface_points)

    # ------------------------------------------------------------------ joints by name
    def test_joint_dict_round_trip_and_limits(self, hand):
        from ..errors import JointLimitError

        values = hand.joints_to_dict(hand.open_joints)
        assert list(values) == hand.joint_names
        assert torch.allclose(hand.joints_from_dict(values), hand.open_joints)
        bad = dict(values)
        first = hand.joint_names[0]
        bad[first] = float(hand.joint_limits[1, 0]) + 1.0
        with pytest.raises(JointLimitError, match=first):
            hand.joints_from_dict(bad)
        with pytest.raises(JointLimitError, match="unknown"):
            hand.joints_from_dict({**values, "no_such_joint": 0.0})

    # ------------------------------------------------------------------ URDF loaders
    def test_urdf_loads_in_yourdfpy(self, hand):
        path = hand.urdf_path()
        if path is None:
            pytest.skip("hand has no URDF")
        yourdfpy = pytest.importorskip("yourdfpy")
        robot = yourdfpy.URDF.load(path, build_scene_graph=True, load_meshes=False)
        names = set(robot.actuated_joint_names)
        assert set(hand.joint_names) <= names

    def test_urdf_loads_in_pytorch_kinematics(self, hand):
        path = hand.urdf_path()
        if path is None:
            pytest.skip("hand has no URDF")
        import pytorch_kinematics as pk

        chain = pk.build_chain_from_urdf(open(path, "rb").read())
        assert set(hand.joint_names) <= set(chain.get_joint_parameter_names())

    def test_urdf_loads_in_sapien(self, hand):
        path = hand.urdf_path()
        if path is None:
            pytest.skip("hand has no URDF")
        sapien = pytest.importorskip("sapien")
        from ..hands.urdf_tools import collision_only_urdf

        scene = sapien.Scene([sapien.physx.PhysxCpuSystem()])
        loader = scene.create_urdf_loader()
        loader.fix_root_link = True
        robot = loader.load(str(collision_only_urdf(path)))
        assert robot is not None, "SAPIEN could not load the URDF"
        names = {j.get_name() for j in robot.get_active_joints()}
        assert set(hand.joint_names) <= names

    def test_urdf_joint_values_name_the_simulated_urdf(self, hand, tmp_path):
        """The joints a simulator drives (:meth:`HandModel.urdf_joint_values`) are the moving
        joints of the URDF it loads: the hand's own, or the one it exports."""
        path = hand.urdf_path() or hand.export_urdf(tmp_path)
        if path is None:
            pytest.skip("hand has no URDF and exports none")
        yourdfpy = pytest.importorskip("yourdfpy")
        robot = yourdfpy.URDF.load(str(path), build_scene_graph=True, load_meshes=False)
        values = hand.urdf_joint_values(hand.open_joints)
        assert set(values) <= set(robot.actuated_joint_names) | set(robot.joint_names)
        assert set(robot.actuated_joint_names) <= set(values), "URDF joints the simulator would leave undriven"
        assert all(isinstance(v, float) and v == v for v in values.values())

    # ------------------------------------------------------------------ collision primitives
    def test_link_primitives_agree_with_signed_distance(self, hand):
        """A hand with primitives on links (:attr:`HandModel.has_link_primitives`) measures
        the same distances per primitive, per pair and as a whole."""
        if not hand.has_link_primitives:
            pytest.skip("hand has no collision primitives on links")
        state = hand.forward(random_pose(hand, 2, seed=9))
        assert hand.surface_links.shape == (hand.num_surface_points,)
        links = state.link_transforms.shape[1]
        assert int(hand.surface_links.min()) >= 0 and int(hand.surface_links.max()) < links
        assert int(hand.primitive_links.min()) >= 0 and int(hand.primitive_links.max()) < links
        g = torch.Generator().manual_seed(4)
        pts = state.surface_points.detach() + 0.01 * torch.randn(state.surface_points.shape, generator=g, dtype=hand.dtype).to(hand.device)
        d = hand.primitive_distances(pts, state.link_transforms)  # (B, M, P)
        assert d.shape == (2, hand.primitive_links.shape[0], pts.shape[1])
        assert torch.allclose(d.min(dim=1).values, hand.signed_distance(state, pts), atol=1e-6)
        prims = torch.randint(d.shape[1], pts.shape[:2], generator=g).to(hand.device)
        pair = hand.primitive_pair_distances(pts, prims, state.link_transforms)
        assert torch.allclose(pair, torch.gather(d, 1, prims[:, None]).squeeze(1), atol=1e-5)
