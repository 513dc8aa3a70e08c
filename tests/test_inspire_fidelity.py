"""The Inspire plugin against the real hand, and its URDF in every loader cmt uses.

Fidelity (needs ``../shared/reference/hands/inspire_hand``, skipped without it):

- kinematics: for random actuated joint vectors within limits, with the mimic joints of
  both hands expanded by their own ``<mimic>`` tags, every fingertip of the plugin's hand
  lands within 1 mm of the same pad point on the real hand, in the shared root frame;
- geometry: the primitives' exposed surface lies within 5 mm of the real links' meshes.

The real URDF has no pad points (its ``*_tip`` links sit at the tip ends), so the pads are
fixed points in the real distal links' frames, measured on the real meshes by
``tools/inspire/fit_primitives.py``; a test checks that they lie on those meshes.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
import torch

REPO = Path(__file__).resolve().parents[1]
PLUGIN_DIR = REPO / "plugins" / "hands" / "inspire"
TOOLS_DIR = REPO / "tools" / "inspire"
REFERENCE = Path(__file__).resolve().parents[1].parent / "shared" / "reference" / "hands" / "inspire_hand"
REFERENCE_URDF = REFERENCE / "inspire_hand_right.urdf"

needs_reference = pytest.mark.skipif(
    not REFERENCE_URDF.is_file(), reason=f"reference Inspire hand not found at {REFERENCE}"
)

#: fingertip pads: (real distal link, point in its frame, metres), measured on the real meshes
REFERENCE_PADS: dict[str, tuple[str, tuple[float, float, float]]] = {
    "thumb_tip": ("thumb_distal", (0.01128, 0.01444, -0.006)),
    "index_tip": ("index_intermediate", (-0.00583, 0.03714, -0.005)),
    "middle_tip": ("middle_intermediate", (-0.00603, 0.04057, -0.005)),
    "ring_tip": ("ring_intermediate", (-0.00583, 0.03714, -0.005)),  # the ring finger uses the index phalanx
    "pinky_tip": ("pinky_intermediate", (-0.00456, 0.02942, -0.005)),
}

#: which real link's geometry each of the plugin's links stands for
REFERENCE_LINK = {
    "wrist_mount": "hand_base_link",
    **{f"{f}_distal": f"{f}_intermediate" for f in ("index", "middle", "ring", "pinky")},
}


# ----------------------------------------------------------------------------- helpers
def _plugin():
    """The plugin module: installed as cmt_plugins, or loaded from its folder."""
    try:
        return importlib.import_module("cmt_plugins.hands.inspire")
    except ImportError:
        name = "_cmt_inspire_under_test"
        if name not in sys.modules:
            spec = importlib.util.spec_from_file_location(name, PLUGIN_DIR / "__init__.py")
            module = importlib.util.module_from_spec(spec)
            sys.modules[name] = module
            spec.loader.exec_module(module)
        return sys.modules[name]


def _build_urdf_module():
    """build_urdf.py is a maintainer script in tools/, not part of the plugin."""
    name = "_cmt_inspire_build_urdf"
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, TOOLS_DIR / "build_urdf.py")
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module  # dataclasses look their module up while the file runs
        spec.loader.exec_module(module)
    return sys.modules[name]


def _mimic_tags(path: Path) -> dict[str, tuple[str, float, float]]:
    root = ET.parse(path).getroot()
    out = {}
    for j in root.findall("joint"):
        m = j.find("mimic")
        if m is not None:
            out[j.get("name")] = (m.get("joint"), float(m.get("multiplier", 1)), float(m.get("offset", 0)))
    return out


def _limits(path: Path) -> dict[str, tuple[float, float]]:
    root = ET.parse(path).getroot()
    return {
        j.get("name"): (float(j.find("limit").get("lower")), float(j.find("limit").get("upper")))
        for j in root.findall("joint")
        if j.get("type") == "revolute"
    }


class _ReferenceHand:
    """The real URDF through pytorch-kinematics, its mimic joints expanded from its own tags."""

    def __init__(self):
        import pytorch_kinematics as pk

        self.chain = pk.build_chain_from_urdf(REFERENCE_URDF.read_bytes()).to(dtype=torch.float64)
        self.names = list(self.chain.get_joint_parameter_names())
        self.mimic = _mimic_tags(REFERENCE_URDF)
        self.limits = _limits(REFERENCE_URDF)
        self.actuated = [n for n in self.names if n not in self.mimic]

    def full(self, values: dict[str, torch.Tensor]) -> torch.Tensor:
        cols = []
        for n in self.names:
            if n in self.mimic:
                src, mult, off = self.mimic[n]
                cols.append(values[src] * mult + off)
            else:
                cols.append(values[n])
        return torch.stack(cols, dim=-1)

    def frames(self, values: dict[str, torch.Tensor]) -> dict:
        return self.chain.forward_kinematics(self.full(values))


@pytest.fixture(scope="module")
def hand():
    return _plugin()._load(dtype=torch.float64)


@pytest.fixture(scope="module")
def reference():
    return _ReferenceHand()


# ----------------------------------------------------------------------------- fidelity
@needs_reference
def test_fingertips_match_reference_within_1mm(hand, reference):
    assert sorted(hand.joint_names) == sorted(reference.actuated)
    g = torch.Generator().manual_seed(0)
    lo, hi = hand.joint_limits
    q = lo + (hi - lo) * torch.rand(200, hand.num_joints, generator=g, dtype=torch.float64)
    state = hand.forward(hand.make_pose(joints=q))  # identity root: world = root frame

    frames = reference.frames({n: q[:, i] for i, n in enumerate(hand.joint_names)})
    errors = {}
    for tip, (link, xyz) in REFERENCE_PADS.items():
        T = frames[link].get_matrix()  # (B, 4, 4) in the reference's root frame
        expected = T[:, :3, :3] @ torch.tensor(xyz, dtype=torch.float64) + T[:, :3, 3]
        got = state.fingertips[:, hand.fingertip_names.index(tip)]
        errors[tip] = float((got - expected).norm(dim=-1).max()) * 1000
    print(f"\nmax fingertip error over 200 poses (mm): {errors}")
    assert max(errors.values()) < 1.0, errors


@needs_reference
def test_reference_pads_lie_on_real_distal_meshes():
    import trimesh

    files = {"thumb_distal": "right_thumb_distal", "index_intermediate": "right_index_intermediate",
             "middle_intermediate": "right_middle_intermediate", "ring_intermediate": "right_index_intermediate",
             "pinky_intermediate": "right_pinky_intermediate"}
    for tip, (link, xyz) in REFERENCE_PADS.items():
        mesh = trimesh.load(REFERENCE / "meshes" / "collision" / f"{files[link]}.obj", force="mesh")
        d = float(trimesh.proximity.closest_point(mesh, np.array([xyz]))[1][0])
        assert d < 0.5e-3, f"{tip}: pad {xyz} is {d * 1000:.2f} mm off the real {link} mesh"


def _reference_meshes() -> dict:
    """Real link → trimesh in its own frame: collision meshes, and for the palm (whose real
    collision is a few coarse boxes) its visual mesh."""
    import trimesh

    root = ET.parse(REFERENCE_URDF).getroot()
    out = {}
    for link in root.findall("link"):
        mesh_el = link.find("collision/geometry/mesh")
        if mesh_el is not None:
            out[link.get("name")] = trimesh.load(REFERENCE / mesh_el.get("filename"), force="mesh")
    out["hand_base_link"] = trimesh.load(REFERENCE / "meshes" / "visual" / "right_base_link.glb", force="mesh")
    return out


@needs_reference
def test_primitive_surface_within_5mm_of_real_meshes(hand, reference):
    """Sample each link's primitives, drop points buried in other primitives (as the hand's
    own surface sampling does), and measure their distance to the real link's mesh with
    both hands at the zero pose, in the shared root frame."""
    import trimesh
    from cmt_core.hands.primitives import local_signed_distance, primitives_to_tensors, sample_primitive_surface

    zero = torch.zeros(1, hand.num_joints, dtype=torch.float64)
    links = hand.link_transforms(hand.make_pose(joints=zero))[0]  # (L, 4, 4) root frame
    ref_frames = reference.frames({n: zero[:, i] for i, n in enumerate(hand.joint_names)})
    meshes = _reference_meshes()
    rng = np.random.default_rng(0)
    index = {n: i for i, n in enumerate(hand.link_names)}
    density = 0.25e6  # sample points per m² (one per 4 mm²)
    pts, owner = [], []
    for m, p in enumerate(hand.primitives):
        local, _ = sample_primitive_surface(p, max(16, int(p.area * density)), rng)
        T = links[index[p.link]].numpy()
        pts.append(local @ T[:3, :3].T + T[:3, 3])
        owner.append(np.full(len(local), m))
    pts, owner = np.concatenate(pts), np.concatenate(owner)
    prim = primitives_to_tensors(hand.primitives, index)
    Tm = links[prim["links"]] @ prim["origins"]  # (M, 4, 4) every primitive in the root frame
    local = (torch.as_tensor(pts)[None] - Tm[:, None, :3, 3]) @ Tm[:, :3, :3]  # (M, n, 3)
    sd = local_signed_distance(prim["kinds"], prim["dims"], local)  # (M, n)
    sd[torch.as_tensor(owner), torch.arange(len(owner))] = float("inf")
    exposed = (sd.min(0).values > -1e-4).numpy()
    prim_link = np.array([p.link for p in hand.primitives])
    per_link = {str(link): pts[exposed & (prim_link[owner] == link)] for link in dict.fromkeys(prim_link)}
    shares, all_d = {}, []
    for link, link_pts in per_link.items():
        ref_link = REFERENCE_LINK.get(link, link)
        T = ref_frames[ref_link].get_matrix()[0].numpy()
        local = (link_pts - T[:3, 3]) @ T[:3, :3]  # into the real link's frame
        _, d, _ = trimesh.proximity.closest_point(meshes[ref_link], local)
        shares[link] = round(float((d < 5e-3).mean()), 4)
        all_d.append(d)
    d = np.concatenate(all_d)
    share = float((d < 5e-3).mean())
    print(f"\nshare of surface points within 5 mm: {share:.4f} (mean {d.mean() * 1000:.2f} mm); per link {shares}")
    assert share >= 0.95, shares
    assert min(shares.values()) >= 0.9, shares


# ----------------------------------------------------------------------------- loaders
def test_urdf_matches_its_generator():
    build = _build_urdf_module()
    assert build.OUTPUT.read_text() == build.urdf_text(), "inspire_right.urdf is stale: run build_urdf.py"


@needs_reference
def test_mimic_ratios_match_reference(hand):
    ours = _mimic_tags(Path(hand.urdf_path()))
    assert ours == _mimic_tags(REFERENCE_URDF)
    assert len(ours) == 6 and hand.num_joints == 6


def test_loads_in_yourdfpy_and_agrees_with_hand(hand):
    import yourdfpy

    urdf = yourdfpy.URDF.load(hand.urdf_path())
    assert sorted(urdf.actuated_joint_names) == sorted(hand.joint_names)
    q = 0.5 * (hand.joint_limits[0] + hand.joint_limits[1])
    urdf.update_cfg({n: float(v) for n, v in zip(hand.joint_names, q)})
    state = hand.forward(hand.make_pose(joints=q[None]))
    for i, tip in enumerate(hand.fingertip_names):
        T = urdf.get_transform(tip, "base")
        assert np.allclose(T[:3, 3], state.fingertips[0, i].numpy(), atol=1e-6), tip


def test_loads_in_pytorch_kinematics(hand):
    import pytorch_kinematics as pk

    chain = pk.build_chain_from_urdf(Path(hand.urdf_path()).read_bytes())
    moving = set(chain.get_joint_parameter_names())
    assert len(moving) == 12 and set(hand.joint_names) <= moving


def test_loads_in_sapien(hand):
    """SAPIEN 3 builds render shapes for ``<visual>`` elements, which needs a rendering
    device; without one the test loads cmt's collision-only copy. SAPIEN keeps the mimic
    joints as active joints (it couples them by tendons where the mimicked joint belongs to
    the parent or a sibling link, so not thumb_distal_joint, which mimics its grandparent's)."""
    sapien = pytest.importorskip("sapien")
    from cmt_core.hands.urdf_tools import collision_only_urdf

    scene = sapien.Scene([sapien.physx.PhysxCpuSystem()])
    try:
        robot = scene.create_urdf_loader().load(hand.urdf_path())
    except RuntimeError as exc:
        if "render" not in str(exc):
            raise
        robot = scene.create_urdf_loader().load(str(collision_only_urdf(hand.urdf_path())))
    active = [j.get_name() for j in robot.get_active_joints()]
    assert sorted(active) == sorted(hand.full_joint_names)
    assert {link.get_name() for link in robot.get_links()} >= {"base", "index_tip", "index_distal", "wrist_mount"}


# ----------------------------------------------------------------------------- the model
def test_registration_and_model(hand):
    from cmt_core import build_registry

    registry = build_registry(autoload=False, builtins=False, plugins=[_plugin()])
    assert registry.hand_names() == ["inspire"]
    spec = registry.hand_spec("inspire")
    assert spec.backend == "urdf" and "6 mimic" in spec.summary
    assert hand.num_joints == 6 and len(hand.full_joint_names) == 12
    assert hand.part_mask.all(), "all 16 canonical parts should be present"
    assert hand.fingertip_names == ["thumb_tip", "index_tip", "middle_tip", "ring_tip", "pinky_tip"]
    assert hand.fingertip_parts.tolist() == [15, 3, 6, 12, 9]


def test_keypoints_lie_on_the_surface(hand):
    """Every keypoint (fingertip pads included) within 2 mm of the collision surface, at the
    zero and the open pose."""
    q = torch.stack([torch.zeros_like(hand.open_joints), hand.open_joints])
    state = hand.forward(hand.make_pose(joints=q))
    sd = hand.signed_distance(state, state.keypoints)
    assert sd.abs().max() < 2e-3, dict(zip(hand.keypoint_names, sd.abs().max(0).values.tolist()))


def test_palm_frame_faces_the_fingertips(hand):
    """The palm normal points to where the open hand's fingertips close, its finger axis to them."""
    state = hand.forward(hand.make_pose())
    centre = torch.tensor(hand.palm.centre, dtype=hand.dtype)
    to_tips = state.fingertips[0] - centre
    assert (to_tips @ torch.tensor(hand.palm.finger, dtype=hand.dtype) > 0.02).all()
    assert (to_tips @ torch.tensor(hand.palm.normal, dtype=hand.dtype) > 0).all()
    assert hand.signed_distance(state, centre[None]).abs().max() < 1e-3
