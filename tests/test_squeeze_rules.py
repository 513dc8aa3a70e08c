"""The two squeeze rules: cmt's scaled step and DexGraspNet's unscaled one (``dexgraspnet`` preset)."""

from __future__ import annotations

import functools

import pytest
import torch

from cmt_core import build_registry
from cmt_core.sim.object_geometry import ObjectGeometry
from cmt_core.sim.physics import get_preset
from cmt_core.sim.protocols import get_protocol
from cmt_core.sim.squeeze import finger_joint_mask, squeeze_joints, squeeze_joints_dexgraspnet
from cmt_core.testing.pinch import box_mesh, pinch_grasp

HALF = 0.0175


@functools.lru_cache(maxsize=None)
def _pinch():
    hand = build_registry().load_hand("shadowhand", surface_points=256)
    return hand, pinch_grasp(hand, HALF)


def _distances(hand, geo, pose, joints):
    st = hand.forward(torch.cat([pose[:, :9], joints], dim=1))
    return torch.as_tensor(geo.query(st.surface_points[0].double().numpy()).distance)


def test_dexgraspnet_rule_one_point_per_part_and_into_the_object():
    hand, pg = _pinch()
    geo = ObjectGeometry(box_mesh(HALF))
    sq = squeeze_joints_dexgraspnet(hand, pg.pose, geo, select=0.001, push=0.001)
    touching = {int(p) for p, d in zip(hand.surface_parts, _distances(hand, geo, pg.pose, pg.pose[:, 9:])) if d < 0.001}
    assert 2 <= sq.selected[0] <= len(touching)  # at most one point per touching part
    d0 = _distances(hand, geo, pg.pose, pg.pose[:, 9:])
    d1 = _distances(hand, geo, pg.pose, sq.joints)
    near = d0 < 0.001
    assert (d1[near] - d0[near]).mean() < -1e-3  # the unscaled step drives the fingers well in
    lo, hi = hand.joint_limits
    assert bool(((sq.joints >= lo - 1e-6) & (sq.joints <= hi + 1e-6)).all())
    held = ~finger_joint_mask(hand, pg.pose)[0]
    assert torch.equal(sq.joints[0, held], pg.pose[0, 9:][held])  # wrist joints stay
    # cmt's rule moves the same contact by its fixed 1 mm, far less
    cmt = squeeze_joints(hand, pg.pose, geo, select=0.001, push=0.001)
    assert cmt.mean_motion[0] == pytest.approx(0.001, rel=0.05)
    assert sq.mean_motion[0] > 2 * cmt.mean_motion[0]


def test_dexgraspnet_rule_leaves_a_far_hand_alone():
    hand, pg = _pinch()
    far = pg.pose.clone()
    far[:, :3] += torch.tensor([0.0, 0.0, 0.2], dtype=far.dtype)
    sq = squeeze_joints_dexgraspnet(hand, far, ObjectGeometry(box_mesh(HALF)))
    assert sq.selected[0] == 0 and torch.equal(sq.joints, far[:, 9:])


def test_presets_name_their_squeeze_rule():
    assert get_preset("dexgraspnet").make_protocol().squeeze_rule == "dexgraspnet"
    for name in ("cmt", "dexgraspbench", "six_directions", "legacy"):
        assert get_preset(name).make_protocol().squeeze_rule == "cmt"
    assert get_protocol("lift").to_dict()["squeeze_rule"] == "cmt"
    with pytest.raises(ValueError, match="squeeze_rule"):
        get_protocol("lift", squeeze_rule="harder")
