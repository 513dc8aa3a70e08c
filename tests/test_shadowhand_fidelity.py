"""The ShadowHand plugin: its URDF loads everywhere, and it agrees with the real hand.

Fidelity tests compare cmt's own URDF with the real ShadowHand URDF and meshes in
``../shared/reference/hands/shadow_hand`` and skip when that folder is absent. Both are
compared in the forearm frame (the real URDF hangs the forearm under a ``world`` link).
"""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import torch

import cmt_plugins.hands.shadowhand as shadow
from cmt_core.hands.description import parse_urdf
from cmt_core.hands.primitives import sample_primitive_surface
from cmt_core.parts import DISTAL_PARTS

REPO = Path(__file__).resolve().parents[1]
REFERENCE = REPO.parent / "shared" / "reference"
REAL_HAND = REFERENCE / "hands" / "shadow_hand"
REAL_URDF = REAL_HAND / "shadow_hand_right.urdf"

JOINTS = [
    "WRJ2", "WRJ1",
    "FFJ4", "FFJ3", "FFJ2", "FFJ1",
    "MFJ4", "MFJ3", "MFJ2", "MFJ1",
    "RFJ4", "RFJ3", "RFJ2", "RFJ1",
    "LFJ5", "LFJ4", "LFJ3", "LFJ2", "LFJ1",
    "THJ5", "THJ4", "THJ3", "THJ2", "THJ1",
]  # fmt: skip
TIPS = ["fftip", "mftip", "rftip", "lftip", "thtip"]


@pytest.fixture(scope="module")
def hand():
    return shadow._load(surface_points=512)  # these tests need no dense surface


@pytest.fixture(scope="module")
def coupled_hand():
    return shadow._load(coupled=True, surface_points=256)


@pytest.fixture(scope="module")
def real_urdf() -> Path:
    if not REAL_URDF.is_file():
        pytest.skip(f"reference ShadowHand not found at {REAL_HAND}")
    return REAL_URDF


def _uniform_joints(hand, n: int, seed: int) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    lo, hi = hand.joint_limits
    return lo + (hi - lo) * torch.rand(n, hand.num_joints, generator=g, dtype=hand.dtype)


# ------------------------------------------------------------------ plugin and URDF
def test_registration_is_cheap():
    """Registering imports neither the kinematics nor the URDF parsers."""
    code = textwrap.dedent(
        """
        import sys
        from cmt_core import build_registry
        import cmt_plugins.hands.shadowhand as plugin
        registry = build_registry(autoload=False, builtins=False, plugins=[plugin])
        spec = registry.hand_spec("shadowhand")
        assert spec.backend == "urdf", spec
        heavy = [m for m in ("pytorch_kinematics", "yourdfpy", "sapien", "trimesh") if m in sys.modules]
        assert not heavy, heavy
        """
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def _build_urdf_module():
    """tools/shadowhand/build_urdf.py, the maintainer script that writes the plugin's URDFs."""
    import importlib.util

    name = "_cmt_shadowhand_build_urdf"
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, REPO / "tools" / "shadowhand" / "build_urdf.py")
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module  # dataclasses look their module up while the file runs
        spec.loader.exec_module(module)
    return sys.modules[name]


@pytest.mark.parametrize("visuals", [False, True], ids=["collision", "visual"])
def test_committed_urdfs_match_generator(tmp_path, visuals):
    build_urdf = _build_urdf_module()

    committed = shadow.HERE / (build_urdf.VISUAL_URDF_NAME if visuals else build_urdf.URDF_NAME)
    fresh = build_urdf.write(tmp_path / "fresh.urdf", visuals=visuals).read_text()
    assert fresh == committed.read_text(), f"{committed.name} is stale: rerun build_urdf.py"


def test_joints_and_parts(hand):
    assert hand.joint_names == JOINTS
    assert hand.pose_dim == 9 + 24
    assert hand.part_mask.all(), "the ShadowHand has all 16 canonical parts"
    assert (hand.joint_limits[0] < hand.joint_limits[1]).all()
    assert ((hand.open_joints >= hand.joint_limits[0]) & (hand.open_joints <= hand.joint_limits[1])).all()


def test_only_primitive_geometry():
    import xml.etree.ElementTree as ET

    for path in (shadow.URDF, shadow.VISUAL_URDF):
        root = ET.parse(path).getroot()
        kinds = {g[0].tag for g in root.iter("geometry")}
        assert kinds <= {"box", "cylinder", "sphere"}, (path.name, kinds)
    assert not ET.parse(shadow.URDF).getroot().findall("link/visual"), "the headless URDF has no visuals"


def test_loads_in_yourdfpy():
    import yourdfpy

    urdf = yourdfpy.URDF.load(str(shadow.URDF), build_collision_scene_graph=True, load_collision_meshes=True)
    assert urdf.actuated_joint_names == JOINTS
    assert urdf.base_link == "forearm"
    assert len(urdf.collision_scene.geometry) > 0
    visual = yourdfpy.URDF.load(str(shadow.VISUAL_URDF))
    assert visual.actuated_joint_names == JOINTS
    assert len(visual.scene.geometry) == len(parse_urdf(shadow.URDF).primitives)  # one visual per primitive


def test_loads_in_pytorch_kinematics():
    import pytorch_kinematics as pk

    chain = pk.build_chain_from_urdf(shadow.URDF.read_bytes())
    assert chain.get_joint_parameter_names() == JOINTS
    frames = chain.forward_kinematics(torch.zeros(1, 24))
    assert set(TIPS) <= set(frames)


def test_loads_in_sapien():
    sapien = pytest.importorskip("sapien")
    scene = sapien.Scene([sapien.physx.PhysxCpuSystem()])
    loader = scene.create_urdf_loader()
    robot = loader.load(str(shadow.URDF))
    assert robot is not None
    # SAPIEN orders joints breadth-first, pytorch-kinematics depth-first: map by name
    names = [j.name for j in robot.get_active_joints()]
    assert len(names) == 24 and sorted(names) == sorted(JOINTS)
    assert {link.name for link in robot.get_links()} >= {"forearm", "palm", *TIPS}


def test_visual_urdf_loads_in_sapien_with_a_renderer():
    sapien = pytest.importorskip("sapien")
    try:
        sapien.render.RenderMaterial()
    except RuntimeError as exc:  # no Vulkan device: primitive visuals cannot be built
        pytest.skip(f"SAPIEN has no rendering device ({exc})")
    scene = sapien.Scene()
    robot = scene.create_urdf_loader().load(str(shadow.VISUAL_URDF))
    assert len(robot.get_active_joints()) == 24


def test_coupled_fingers(hand, coupled_hand):
    assert coupled_hand.num_joints == 20
    assert set(coupled_hand.joint_names) == set(JOINTS) - {"FFJ1", "MFJ1", "RFJ1", "LFJ1"}
    q = _uniform_joints(coupled_hand, 1, seed=3)[0]
    full = coupled_hand.full_joint_dict(q)
    assert set(full) == set(JOINTS)
    for f in ("FF", "MF", "RF", "LF"):
        assert full[f"{f}J1"] == full[f"{f}J2"]
    assert full["THJ1"] == pytest.approx(float(q[coupled_hand.joint_names.index("THJ1")]))
    # same open pose; the coupled hand moves like the free hand with J1 set to J2
    open_free = hand.joints_to_dict(hand.open_joints)
    for name, value in coupled_hand.full_joint_dict(coupled_hand.open_joints).items():
        assert value == pytest.approx(open_free[name]), name
    free = torch.tensor([full[n] for n in hand.joint_names])
    a = coupled_hand.link_transforms(coupled_hand.make_pose(joints=q[None]))
    b = hand.link_transforms(hand.make_pose(joints=free[None]))
    assert torch.allclose(a, b, atol=1e-6)


def test_keypoints_lie_on_the_surface(hand):
    assert len(hand.fingertip_names) == 5
    assert sorted(hand.fingertip_parts.tolist()) == sorted(DISTAL_PARTS.values())
    assert 15 <= len(hand.keypoint_names) <= 20
    state = hand.forward(hand.make_pose())
    sd = hand.signed_distance(state, state.keypoints)[0]
    assert sd.abs().max() < 2e-3, dict(zip(hand.keypoint_names, sd.tolist()))


def test_open_pose_is_a_pregrasp(hand):
    """Fingertip pads lie on the palm's inner side; the thumb is swung out to oppose them."""
    state = hand.forward(hand.make_pose())
    centre = torch.tensor(hand.palm.centre)
    normal = torch.tensor(hand.palm.normal)
    height = (state.fingertips[0] - centre) @ normal  # (F,) along the palm normal
    assert (height > 0).all(), height
    thumb = hand.fingertip_names.index("th_pad")
    assert height[thumb] > 0.03, "the thumb should stand out of the palm plane"


# ------------------------------------------------------------------ fidelity
def test_fingertips_match_real_hand(real_urdf, hand):
    """(a) 200 random joint vectors: every tip frame within 1 mm of the real hand's."""
    import pytorch_kinematics as pk

    real = pk.build_chain_from_urdf(real_urdf.read_bytes()).to(dtype=torch.float64)
    assert real.get_joint_parameter_names() == JOINTS
    q = _uniform_joints(hand, 200, seed=0)
    frames = real.forward_kinematics(q.double())
    to_forearm = torch.linalg.inv(frames["forearm"].get_matrix())
    ours = hand.link_transforms(hand.make_pose(joints=q)).double()
    for tip in TIPS:
        theirs = (to_forearm @ frames[tip].get_matrix())[:, :3, 3]
        mine = ours[:, hand.link_names.index(tip), :3, 3]
        err = (theirs - mine).norm(dim=-1).max().item()
        assert err < 1e-3, f"{tip}: {err * 1e3:.3f} mm from the real hand"


def _real_link_geometry(urdf_path: Path) -> dict:
    """Each link's real collision geometry as one trimesh, in the forearm frame, zero pose."""
    import trimesh
    import yourdfpy

    urdf = yourdfpy.URDF.load(str(urdf_path), load_meshes=False, build_collision_scene_graph=False)
    out = {}
    for name, link in urdf.link_map.items():
        parts = []
        for c in link.collisions:
            g = c.geometry
            if g.box is not None:
                m = trimesh.creation.box(extents=g.box.size)
            elif g.cylinder is not None:
                m = trimesh.creation.cylinder(radius=g.cylinder.radius, height=g.cylinder.length, sections=96)
            elif g.sphere is not None:
                m = trimesh.creation.icosphere(subdivisions=4, radius=g.sphere.radius)
            else:
                m = trimesh.load(urdf_path.parent / g.mesh.filename, force="mesh")
                scale = 1.0 if g.mesh.scale is None else np.broadcast_to(np.asarray(g.mesh.scale, float), (3,))
                m.apply_transform(np.diag([*np.broadcast_to(scale, (3,)), 1.0]))
            m.apply_transform(np.eye(4) if c.origin is None else c.origin)
            parts.append(m)
        if parts:
            mesh = trimesh.util.concatenate(parts)
            mesh.apply_transform(urdf.get_transform(frame_to=name, frame_from="forearm"))
            out[name] = mesh
    return out


def test_collision_surface_matches_real_hand(real_urdf, hand):
    """(b) The primitive collision surface lies within 5 mm of the real geometry.

    Samples each link's primitives (the part of their surface not buried in another
    primitive), places them in the forearm frame at the zero pose, and measures the
    distance to the same link's real collision geometry (meshes and primitives), sampled
    at one point per mm² (the nearest sample overestimates the distance by < 1 mm).
    """
    import trimesh
    from scipy.spatial import cKDTree

    real = _real_link_geometry(real_urdf)
    prims = parse_urdf(shadow.URDF).primitives
    zero = hand.make_pose(joints=torch.zeros(1, hand.num_joints))
    state = hand.forward(zero)
    T = state.link_transforms[0].double().numpy()
    rng = np.random.default_rng(0)
    names = sorted({p.link for p in prims})
    samples = {}
    for name in names:  # ~300 points per link, spread over its primitives by area
        assert name in real, f"link {name} has no real collision geometry to compare with"
        mine = [p for p in prims if p.link == name]
        area = np.array([p.area for p in mine])
        counts = np.maximum(20, np.round(300 * area / area.sum())).astype(int)
        local = np.concatenate([sample_primitive_surface(p, n, rng)[0] for p, n in zip(mine, counts)])
        Tl = T[hand.link_names.index(name)]
        samples[name] = local @ Tl[:3, :3].T + Tl[:3, 3]
    every = np.concatenate(list(samples.values()))
    sd = hand.signed_distance(state, torch.as_tensor(every, dtype=hand.dtype)[None])[0].numpy()
    exposed = np.split(sd > -5e-4, np.cumsum([len(v) for v in samples.values()])[:-1])
    within, counts = {}, {}
    for name, keep in zip(names, exposed):
        pts = samples[name][keep]  # exposed surface only
        if len(pts) == 0:
            continue  # buried in other links (the thumb base ball inside the thumb's)
        dense = trimesh.sample.sample_surface(real[name], int(max(2000, real[name].area / 1e-6)), seed=0)[0]
        dist, _ = cKDTree(dense).query(pts)
        within[name], counts[name] = float((dist < 5e-3).mean()), len(pts)
    overall = sum(within[k] * counts[k] for k in within) / sum(counts.values())
    assert overall >= 0.95, within
    assert min(within.values()) >= 0.85, within
