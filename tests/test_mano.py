"""The MANO hand plugin: built-in articulated hand, official-file loader, URDF export.

The official MANO_RIGHT.pkl cannot be shipped, so the loader and the skinning are tested on
a SYNTHETIC file with the official file's structure, written here: arrays of the real shapes
(778 vertices, 1538 faces, 16 joints, 10 shape and 135 pose blend shapes, PCA basis),
``shapedirs`` as a pickled ``chumpy.ch.Ch`` from a fake chumpy module that is removed again
before loading, ``J_regressor`` as a scipy sparse matrix, pickle protocol 2. Its geometry
is sampled from the built-in hand at rest, so both backends share joints and fingertips.
"""

from __future__ import annotations

import contextlib
import importlib
import logging
import pickle
import sys
import xml.etree.ElementTree as ET

import numpy as np
import pytest
import scipy.sparse
import torch
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from cmt_core import DescriptionError, build_registry
from cmt_core.errors import CmtError
from cmt_core.testing import HandContractTests, random_pose

try:
    mano = importlib.import_module("cmt_plugins.hands.mano")
except ImportError:  # running from a checkout without `pip install -e .`
    mano = importlib.import_module("plugins.hands.mano")
builtin = importlib.import_module(mano.__name__ + ".builtin")
official = importlib.import_module(mano.__name__ + ".official")
skeleton = importlib.import_module(mano.__name__ + ".skeleton")
urdf_export = importlib.import_module(mano.__name__ + ".urdf_export")
model_file = importlib.import_module(mano.__name__ + ".model_file")

F64 = torch.float64
TIP_IDS = official.TIP_VERTEX_IDS
WRIST = np.array(builtin.MANO_TEMPLATE_WRIST_M)  # synthetic model frame: wrist where MANO has it


def _registry():
    return build_registry(autoload=False, builtins=False, plugins=[mano])


@pytest.fixture(autouse=True)
def _no_mano_env(monkeypatch):
    for var in mano.MODEL_ENV_VARS:
        monkeypatch.delenv(var, raising=False)


# ============================================================== synthetic official file
FAKE_CH = '''
class Ch(object):
    """Just enough of chumpy.ch.Ch to pickle like it: the array lives under 'x'."""
    def __init__(self, x):
        self.x = x
        self._cache = {}
    def __getstate__(self):
        return {"x": self.x, "_dirty_vars": set(), "_depends_on_deps": {}}
'''
FAKE_REORDERING = '''
class Select(object):
    def __init__(self, a, idxs):
        self.a = a
        self.idxs = idxs
'''


@contextlib.contextmanager
def fake_chumpy(root):
    """A throwaway ``chumpy`` package on sys.path; removed (modules and path) on exit."""
    if "chumpy" in sys.modules:
        pytest.skip("a real chumpy is imported; the no-chumpy loading test needs it absent")
    pkg = root / "chumpy"
    pkg.mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "ch.py").write_text(FAKE_CH)
    (pkg / "reordering.py").write_text(FAKE_REORDERING)
    sys.path.insert(0, str(root))
    try:
        yield importlib.import_module("chumpy.ch"), importlib.import_module("chumpy.reordering")
    finally:
        sys.path.remove(str(root))
        for name in [m for m in sys.modules if m == "chumpy" or m.startswith("chumpy.")]:
            del sys.modules[name]


def synthetic_arrays(seed: int = 0) -> dict:
    """Arrays with the official file's structure, geometry from the built-in hand at rest."""
    rng = np.random.default_rng(seed)
    ref = builtin.ManoBuiltinHand(surface_points=778, dtype=F64)
    st = ref.forward(ref.make_pose(joints=torch.zeros(1, 45, dtype=F64)))
    v = st.surface_points[0].numpy().copy()
    nrm = st.surface_normals[0].numpy().copy()
    parts = ref.surface_parts.numpy().copy()
    joints = st.keypoints[0, :16].numpy()
    tips = st.fingertips[0].numpy()
    # put MANO's fingertip vertex ids at the tips: the distal vertex nearest each tip
    perm = np.arange(778)
    for fi, f in enumerate(skeleton.FINGERS):
        distal = skeleton.FINGER_JOINTS[f][2]
        cand = np.nonzero(parts == distal)[0]
        src = cand[np.argmin(np.linalg.norm(v[cand] - tips[fi], axis=1))]
        pos = int(np.nonzero(perm == src)[0][0])
        perm[pos], perm[TIP_IDS[f]] = perm[TIP_IDS[f]], perm[pos]
    v, nrm, parts = v[perm], nrm[perm], parts[perm]
    for fi, f in enumerate(skeleton.FINGERS):
        v[TIP_IDS[f]] = tips[fi]
    # skinning weights: own part, blended 30 % into the parent near the joint
    W = np.zeros((778, 16))
    W[np.arange(778), parts] = 1.0
    for i in range(778):
        j = parts[i]
        if j > 0 and i not in TIP_IDS.values() and np.linalg.norm(v[i] - joints[j]) < 0.012:
            W[i, j], W[i, skeleton.MANO_PARENTS[j]] = 0.7, 0.3
    # faces: two triangles per vertex with its nearest neighbours on the same part, outward
    first, second = [], []  # every vertex gets its first triangle; second ones fill up to 1538
    for j in range(16):
        idx = np.nonzero(parts == j)[0]
        _, nb = cKDTree(v[idx]).query(v[idx], k=4)
        for row in nb:
            a, b, c, d = idx[row]
            for out, tri in ((first, (a, b, c)), (second, (a, c, d))):
                n = np.cross(v[tri[1]] - v[tri[0]], v[tri[2]] - v[tri[0]])
                out.append(tri if n @ (nrm[tri[0]] + nrm[tri[1]] + nrm[tri[2]]) >= 0 else (tri[0], tri[2], tri[1]))
    faces = np.array((first + second)[:1538], dtype=np.uint32)
    v += WRIST
    J = joints + WRIST
    # joint regressor: minimal-norm weights (sum 1) on 12 nearby vertices reproducing J exactly
    rows, cols, vals = [], [], []
    for j in range(16):
        near = np.argsort(np.linalg.norm(v - J[j], axis=1))[:12]
        A = np.vstack([v[near].T, np.ones(12)])
        u = np.full(12, 1 / 12)
        w = u + A.T @ np.linalg.solve(A @ A.T, np.append(J[j], 1.0) - A @ u)
        rows += [j] * 12
        cols += near.tolist()
        vals += w.tolist()
    J_reg = scipy.sparse.csc_matrix((vals, (rows, cols)), shape=(16, 778))
    # pose blend shapes act only on vertices skinned to the joint's subtree (not the tips)
    posedirs = np.zeros((778, 3, 135))
    for j in range(1, 16):
        support = W[:, skeleton.subtree(j)].sum(1) > 0
        support[list(TIP_IDS.values())] = False
        posedirs[support, :, 9 * (j - 1): 9 * j] = rng.normal(0, 0.003, (int(support.sum()), 3, 9))
    comps, _ = np.linalg.qr(rng.normal(size=(45, 45)))
    return {
        "v_template": v,
        "shapedirs": rng.normal(0, 0.002, (778, 3, 10)),
        "posedirs": posedirs,
        "J_regressor": J_reg,
        "kintree_table": np.array([[4294967295] + list(skeleton.MANO_PARENTS[1:]), list(range(16))], dtype=np.int64),
        "weights": W,
        "f": faces,
        "hands_components": comps.T.copy(),
        "hands_mean": rng.normal(0, 0.1, 45),
        "J": J,
        "bs_style": "lbs",
        "bs_type": "lrotmin",
        # test-only facts (not in a real file)
        "_normals": nrm,
        "_parts": parts,
    }


def write_pickle(path, arrays: dict, chumpy_modules=None) -> None:
    data = {k: val for k, val in arrays.items() if not k.startswith("_")}
    if chumpy_modules is not None:
        ch, reordering = chumpy_modules
        data["shapedirs"] = ch.Ch(data["shapedirs"])
        data["hands_coeffs"] = ch.Ch(np.zeros((4, 45)))
        data["extra_expression"] = reordering.Select(ch.Ch(np.arange(3.0)), [0, 2])
    with open(path, "wb") as fh:
        pickle.dump(data, fh, protocol=2)


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    """(path of a synthetic MANO_RIGHT.pkl written with fake chumpy objects, its arrays)."""
    arrays = synthetic_arrays()
    root = tmp_path_factory.mktemp("mano")
    path = root / "MANO_RIGHT.pkl"
    with fake_chumpy(root / "fake_site") as mods:
        write_pickle(path, arrays, mods)
    assert "chumpy" not in sys.modules and not any("fake_site" in p for p in sys.path)
    return path, arrays


@pytest.fixture(scope="module")
def official_hand(synthetic):
    return official.ManoOfficialHand(synthetic[0], dtype=F64)


@pytest.fixture(scope="module")
def builtin_hand():
    return builtin.ManoBuiltinHand()


# ============================================================== contract (both backends)
class TestManoBuiltinContract(HandContractTests):
    @pytest.fixture(scope="class")
    def hand(self):
        return _registry().load_hand("mano", backend="builtin")

    def test_deterministic_load(self, hand):
        again = _registry().load_hand("mano", backend="builtin")
        assert torch.equal(again.surface_parts, hand.surface_parts)
        pose = random_pose(hand, 2, seed=5)
        assert torch.allclose(again.forward(pose).surface_points, hand.forward(pose).surface_points)


class TestManoOfficialContract(HandContractTests):
    @pytest.fixture(scope="class")
    def hand(self, synthetic):
        return _registry().load_hand("mano", model_path=synthetic[0])

    def test_deterministic_load(self, hand, synthetic):
        again = _registry().load_hand("mano", model_path=synthetic[0])
        pose = random_pose(hand, 2, seed=5)
        assert torch.equal(again.forward(pose).surface_points, hand.forward(pose).surface_points)


# ============================================================== registration and backends
def test_registration_is_cheap_and_names_mano():
    reg = _registry()
    assert reg.hand_names() == ["mano"]
    assert "mano" in reg.hand_spec("mano").summary.lower()


def test_default_backend_is_builtin_and_says_so_once(caplog, monkeypatch):
    import cmt_plugins.hands.mano as mano_plugin

    monkeypatch.setattr(mano_plugin, "_BUILTIN_NOTICE_SHOWN", False)
    with caplog.at_level(logging.INFO, logger="cmt.hands.mano"):
        hand = _registry().load_hand("mano", surface_points=256)
        again = _registry().load_hand("mano", surface_points=256)
    assert hand.backend == again.backend == "mano-builtin"
    notices = [r for r in caplog.records if "mano-builtin" in r.getMessage()]
    # a warning the first time a process loads the hand, a debug-level note after that
    assert [r.levelno for r in notices] == [logging.WARNING, logging.INFO]


def test_official_backend_from_env_var_and_folder(synthetic, monkeypatch, caplog):
    path, _ = synthetic
    monkeypatch.setenv("CMT_MANO_MODEL", str(path.parent))  # a folder holding MANO_RIGHT.pkl
    with caplog.at_level(logging.INFO, logger="cmt.hands.mano"):
        hand = _registry().load_hand("mano")
    assert hand.backend == "mano-official" and hand.model_path == str(path)
    assert any("mano-official" in r.getMessage() for r in caplog.records)
    # explicit backend='builtin' wins over the environment
    assert _registry().load_hand("mano", backend="builtin", surface_points=128).backend == "mano-builtin"


def test_missing_model_path_raises_instead_of_falling_back(tmp_path, monkeypatch):
    with pytest.raises(DescriptionError, match="does not exist"):
        _registry().load_hand("mano", model_path=tmp_path / "nope.pkl")
    monkeypatch.setenv("MANO_MODEL_PATH", str(tmp_path / "missing.pkl"))
    with pytest.raises(DescriptionError, match=r"\$MANO_MODEL_PATH"):
        _registry().load_hand("mano")
    with pytest.raises(DescriptionError, match="MANO_RIGHT.pkl"):
        _registry().load_hand("mano", model_path=tmp_path)  # a folder without the file
    monkeypatch.delenv("MANO_MODEL_PATH")
    with pytest.raises(DescriptionError, match="model_path"):
        _registry().load_hand("mano", backend="official")


# ============================================================== shared conventions
def test_joint_names_follow_mano_order(builtin_hand, official_hand):
    for hand in (builtin_hand, official_hand):
        assert hand.num_joints == 45
        assert hand.joint_names[:4] == ["index1_x", "index1_y", "index1_z", "index2_x"]
        assert hand.joint_names[18:21] == ["little1_x", "little1_y", "little1_z"]
        assert hand.joint_names[-3:] == ["thumb3_x", "thumb3_y", "thumb3_z"]
        assert hand.keypoint_names[:16] == list(skeleton.MANO_JOINT_NAMES)
        assert hand.fingertip_names == ["index_tip", "middle_tip", "little_tip", "ring_tip", "thumb_tip"]
        assert hand.fingertip_parts.tolist() == [3, 6, 9, 12, 15]


def test_limits_are_finite_contain_rest_and_flexion_dominates(builtin_hand):
    lo, hi = builtin_hand.joint_limits.reshape(2, 15, 3)
    assert torch.isfinite(lo).all() and (lo < 0).all() and (hi > 0).all()
    assert (hi - lo).max() < 2 * np.pi
    # finger z (flexion) allows ≥ 90° of curl and little hyperextension at PIP
    assert (hi[:12, 2] > np.radians(90)).all()
    assert hi[1, 2] > -lo[1, 2] * 3  # index2 (PIP): flexion ≫ extension


def test_flexion_about_z_curls_towards_the_palm(builtin_hand, official_hand):
    for hand in (builtin_hand, official_hand):
        joints = torch.zeros(1, 45, dtype=hand.dtype)
        rest = hand.forward(hand.make_pose(joints=joints))
        joints[0, 2] = joints[0, 5] = 0.8  # index1_z, index2_z
        bent = hand.forward(hand.make_pose(joints=joints))
        n = torch.tensor(hand.palm.normal, dtype=hand.dtype)
        i = hand.fingertip_names.index("index_tip")
        move = bent.fingertips[0, i] - rest.fingertips[0, i]
        assert move @ n > 0.02, "index tip moves out of the palm side"
        # the rotation happens at the joint: index1 itself stays put, others untouched
        assert torch.allclose(bent.keypoints[0, 1], rest.keypoints[0, 1], atol=1e-7)
        assert torch.allclose(bent.fingertips[0, 1:], rest.fingertips[0, 1:], atol=1e-6)


def test_palm_frame(builtin_hand, official_hand):
    for hand in (builtin_hand, official_hand):
        n, f = np.array(hand.palm.normal), np.array(hand.palm.finger)
        assert np.allclose(n, [0, -1, 0], atol=0.05) and np.allclose(f, [-1, 0, 0], atol=0.1)
        state = hand.forward(hand.make_pose(batch_size=1))
        c = torch.tensor([hand.palm.centre], dtype=hand.dtype)
        assert abs(float(hand.signed_distance(state, c))) < 0.004, "palm centre lies on the palm surface"
        part0 = state.part_centres[0, 0]
        assert (c[0] - part0) @ torch.tensor(n, dtype=hand.dtype) > 0, "centre is on the palm (inner) side"


def test_mano_param_round_trip(builtin_hand, official_hand):
    g = torch.Generator().manual_seed(0)
    for hand in (builtin_hand, official_hand):
        hp = 0.3 * torch.randn(4, 45, generator=g, dtype=F64).to(hand.dtype)
        go = torch.randn(4, 3, generator=g, dtype=F64).to(hand.dtype)
        tr = 0.1 * torch.randn(4, 3, generator=g, dtype=F64).to(hand.dtype)
        back = hand.to_mano_params(hand.from_mano_params(hp, go, tr))
        assert torch.allclose(back["hand_pose"], hp)
        assert torch.allclose(back["transl"], tr, atol=1e-6)
        R = lambda a: Rotation.from_rotvec(a.double().numpy()).as_matrix()  # noqa: E731
        assert np.allclose(R(back["global_orient"]), R(go), atol=1e-5)


# ============================================================== built-in backend
def test_builtin_shapes_parts_and_gradients(builtin_hand):
    hand = builtin_hand
    assert hand.backend == "mano-builtin" and hand.num_surface_points == 1024
    assert hand.parts_present == list(range(16))
    pose = random_pose(hand, 3, seed=1).requires_grad_(True)
    state = hand.forward(pose)
    assert state.link_transforms.shape == (3, 16, 4, 4) and state.keypoints.shape == (3, 21, 3)
    loss = (state.surface_points * torch.randn_like(state.surface_points)).sum()
    loss = loss + hand.signed_distance(state, state.fingertips + 0.01).sum()
    loss.backward()
    assert torch.isfinite(pose.grad).all() and (pose.grad.abs().sum(0) > 0).all()


def test_builtin_fingertips_within_2mm_of_surface(builtin_hand):
    hand = builtin_hand
    g = torch.Generator().manual_seed(2)
    joints = hand.open_joints + 0.3 * (torch.rand(16, 45, generator=g) - 0.5)
    joints = torch.cat([hand.open_joints[None], torch.zeros(1, 45), hand.clamp_joints(joints)])
    state = hand.forward(hand.make_pose(joints=joints))
    sd = hand.signed_distance(state, state.fingertips)
    assert sd.abs().max() < 0.002
    # and the tips are the extremities of their fingers at rest
    rest = hand.forward(hand.make_pose(joints=torch.zeros(1, 45)))
    hl = float((rest.fingertips[0, 1] - rest.keypoints[0, 0]).norm())
    assert abs(hl - 0.19) < 0.002, f"median hand length is {hl:.4f} m"


def test_builtin_betas_change_size():
    def measure(betas):
        h = builtin.ManoBuiltinHand(betas=betas, surface_points=64)
        k = h.forward(h.make_pose(joints=torch.zeros(1, 45))).keypoints[0]
        names = h.keypoint_names
        at = lambda n: k[names.index(n)]  # noqa: E731
        return {
            "length": float((at("middle_tip") - at("wrist")).norm()),
            "breadth": float(at("index1")[2] - at("little1")[2]),  # lateral MCP span (+z = radial)
            "finger": float((at("middle_tip") - at("middle1")).norm()),
            "palm": float((at("middle1") - at("wrist")).norm()),
            "thick": float(h.anatomy.palm_size[1]),
        }

    base = measure(None)
    big = measure([2.0])
    assert big["length"] == pytest.approx(1.1 * base["length"], rel=1e-6)
    wide = measure([0, 2.0])
    assert wide["breadth"] == pytest.approx(1.1 * base["breadth"], rel=1e-6)
    assert wide["finger"] == pytest.approx(base["finger"], rel=1e-6)
    long = measure([0, 0, 2.0])
    assert long["finger"] == pytest.approx(1.08 * base["finger"], rel=1e-6)
    assert long["palm"] == pytest.approx(base["palm"], rel=1e-6)
    assert measure([0, 0, 0, 2.0])["thick"] == pytest.approx(1.1 * base["thick"])
    with pytest.raises(ValueError, match="betas"):
        builtin.ManoBuiltinHand(betas=[9.0])
    with pytest.raises(ValueError, match="at most 10"):
        builtin.ManoBuiltinHand(betas=[0.0] * 11)


def test_builtin_has_no_pca(builtin_hand):
    assert not builtin_hand.has_pca
    with pytest.raises(CmtError, match="hands_components"):
        builtin_hand.pca_to_pose(torch.zeros(1, 6))


def test_builtin_urdf_export_matches_kinematics(tmp_path):
    pk = pytest.importorskip("pytorch_kinematics")
    hand = builtin.ManoBuiltinHand(betas=[0.5, -0.5, 1.0], dtype=F64, surface_points=128)
    path = hand.export_urdf(tmp_path)
    root = ET.parse(path).getroot()
    joints = root.findall("joint")
    assert len(joints) == 45 and all(j.get("type") == "revolute" for j in joints)
    assert len(root.findall("link")) == 16 + 30
    kinds = [g.tag for link in root.findall("link") for c in link.findall("collision") for g in c.find("geometry")]
    assert kinds.count("box") == 1 and kinds.count("cylinder") == 15 and kinds.count("sphere") == 30
    limits = {j.get("name"): (float(j.find("limit").get("lower")), float(j.find("limit").get("upper"))) for j in joints}

    chain = pk.build_chain_from_urdf(path.read_bytes()).to(dtype=F64)
    g = torch.Generator().manual_seed(7)
    lo, hi = hand.joint_limits
    q = lo + (hi - lo) * torch.rand(32, 45, generator=g, dtype=F64)
    targets = hand.urdf_joint_targets(q)
    for name, value in targets.items():
        a, b = limits[name]
        assert ((value >= a) & (value <= b)).all(), f"{name} leaves its URDF limits"
    th = torch.stack([targets[n] for n in chain.get_joint_parameter_names()], dim=1)
    fk = chain.forward_kinematics(th)
    ours = hand.link_transforms(hand.make_pose(joints=q))  # identity root
    for i, link in enumerate(hand.link_names):
        m = fk[link].get_matrix()
        assert (m[:, :3, 3] - ours[:, i, :3, 3]).norm(dim=-1).max() < 1e-4, link
        assert (m[:, :3, :3] - ours[:, i, :3, :3]).abs().max() < 1e-4, link


def test_builtin_urdf_collision_matches_primitives(tmp_path):
    from cmt_core.hands.description import parse_urdf

    hand = builtin.ManoBuiltinHand(surface_points=64)
    facts = parse_urdf(hand.export_urdf(tmp_path))
    caps = [p for p in hand.primitives if p.kind == "capsule"]
    cyl = [p for p in facts.primitives if p.kind == "cylinder"]
    assert sorted(p.link for p in cyl) == sorted(p.link for p in caps)
    for p in caps:
        c = next(x for x in cyl if x.link == p.link)
        assert np.allclose(c.dims, p.dims, atol=1e-7) and np.allclose(c.origin_matrix(), p.origin_matrix(), atol=1e-6)


def test_builtin_urdf_loads_in_sapien(tmp_path):
    sapien = pytest.importorskip("sapien")
    from cmt_core.hands.urdf_tools import collision_only_urdf  # no render device needed

    path = builtin.ManoBuiltinHand(surface_points=64).export_urdf(tmp_path)
    scene = sapien.Scene([sapien.physx.PhysxCpuSystem()])
    loader = scene.create_urdf_loader()
    loader.fix_root_link = True
    robot = loader.load(str(collision_only_urdf(path)))
    assert robot is not None
    assert {j.get_name() for j in robot.get_active_joints()} == set(urdf_export.urdf_joint_names())


def test_euler_conversion_round_trip():
    g = torch.Generator().manual_seed(3)
    aa = 0.8 * torch.randn(64, 3, generator=g, dtype=F64)
    m = urdf_export.axis_angle_to_matrix(aa)
    assert torch.allclose(urdf_export.euler_xyz_to_matrix(urdf_export.matrix_to_euler_xyz(m)), m, atol=1e-10)


# ============================================================== official backend (synthetic)
def test_official_loads_without_chumpy(official_hand, synthetic):
    assert "chumpy" not in sys.modules
    hand = official_hand
    assert hand.backend == "mano-official"
    assert hand.num_surface_points == 778 and hand.faces.shape == (1538, 3)
    assert hand.has_pca


def reference_mano(arrays, betas, full_pose, transl):
    """MANO's formula written out directly in numpy (global orient = joint 0)."""
    v_shaped = arrays["v_template"] + arrays["shapedirs"] @ betas
    J = arrays["J_regressor"].toarray() @ v_shaped
    R = Rotation.from_rotvec(full_pose).as_matrix()  # (16, 3, 3)
    v_posed = v_shaped + arrays["posedirs"] @ (R[1:] - np.eye(3)).ravel()
    parents = skeleton.MANO_PARENTS
    G = np.zeros((16, 4, 4))
    for i in range(16):
        local = np.eye(4)
        local[:3, :3] = R[i]
        local[:3, 3] = J[i] - (J[parents[i]] if i else 0)
        G[i] = local if i == 0 else G[parents[i]] @ local
    A = G.copy()
    A[:, :3, 3] -= np.einsum("kij,kj->ki", G[:, :3, :3], J)
    T = np.einsum("vk,kij->vij", arrays["weights"], A)
    verts = np.einsum("vij,vj->vi", T[:, :3, :3], v_posed) + T[:, :3, 3] + transl
    return verts, G[:, :3, 3] + transl


def test_official_lbs_matches_numpy_reference(synthetic):
    path, arrays = synthetic
    rng = np.random.default_rng(1)
    betas = rng.normal(size=10)
    hand = official.ManoOfficialHand(path, betas=betas, dtype=F64)
    for _ in range(3):
        full = rng.normal(0, 0.5, (16, 3))
        transl = rng.normal(0, 0.1, 3)
        verts, joints = reference_mano(arrays, betas, full, transl)
        pose = hand.from_mano_params(torch.tensor(full[1:].reshape(1, 45)), torch.tensor(full[None, 0]), torch.tensor(transl[None]))
        state = hand.forward(pose)
        assert np.abs(state.extras["vertices"][0].numpy() - verts).max() < 1e-10
        assert np.abs(state.extras["joints"][0].numpy() - joints).max() < 1e-10


def test_official_zero_pose_gives_template(official_hand, synthetic):
    _, arrays = synthetic
    hand = official_hand
    state = hand.forward(hand.from_mano_params(torch.zeros(1, 45, dtype=F64)))
    assert np.abs(state.extras["vertices"][0].numpy() - arrays["v_template"]).max() < 1e-12
    # cmt's root is the wrist: identity root at the origin = template shifted by −J_0
    state = hand.forward(hand.make_pose(joints=torch.zeros(1, 45, dtype=F64)))
    assert np.abs(state.surface_points[0].numpy() - (arrays["v_template"] - arrays["J"][0])).max() < 1e-12


@pytest.mark.parametrize("joint", [2, 7, 13])
def test_official_single_joint_moves_only_its_subtree(official_hand, synthetic, joint):
    _, arrays = synthetic
    hand = official_hand
    q = torch.zeros(2, 45, dtype=F64)
    q[1, 3 * (joint - 1): 3 * joint] = torch.tensor([0.2, -0.3, 0.7], dtype=F64)
    v = hand.forward(hand.make_pose(joints=q)).extras["vertices"]
    moved = ((v[1] - v[0]).norm(dim=-1) > 1e-12).numpy()
    support = arrays["weights"][:, skeleton.subtree(joint)].sum(1) > 0
    assert moved.any() and not (moved & ~support).any()


def test_official_parts_are_argmax_weights(official_hand, synthetic):
    _, arrays = synthetic
    assert official_hand.surface_parts.tolist() == arrays["weights"].argmax(1).tolist()
    assert official_hand.parts_present == list(range(16))


def test_official_surface_point_subset(synthetic, official_hand):
    hand = official.ManoOfficialHand(synthetic[0], surface_points=300)
    assert hand.num_surface_points == 300 and hand.parts_present == list(range(16))
    state = hand.forward(hand.make_pose(batch_size=2))
    assert state.surface_points.shape == (2, 300, 3) and state.extras["vertices"].shape == (2, 778, 3)
    with pytest.raises(ValueError, match="surface_points"):
        official.ManoOfficialHand(synthetic[0], surface_points=2000)


def test_official_normals_follow_the_surface(official_hand, synthetic):
    _, arrays = synthetic
    state = official_hand.forward(official_hand.make_pose(joints=torch.zeros(1, 45, dtype=F64)))
    cos = (state.surface_normals[0].numpy() * arrays["_normals"]).sum(1)
    assert np.median(cos) > 0.9


def test_official_fingertip_vertices_are_at_the_tips(official_hand, synthetic):
    _, arrays = synthetic
    hand = official_hand
    state = hand.forward(hand.make_pose(joints=torch.zeros(1, 45, dtype=F64)))
    v = arrays["v_template"]
    parts = arrays["weights"].argmax(1)
    for fi, f in enumerate(skeleton.FINGERS):
        vid, distal = TIP_IDS[f], skeleton.FINGER_JOINTS[f][2]
        assert np.allclose(state.fingertips[0, fi].numpy(), v[vid] - arrays["J"][0])
        reach = np.linalg.norm(v[parts == distal] - arrays["J"][distal], axis=1)
        assert np.linalg.norm(v[vid] - arrays["J"][distal]) >= reach.max() - 1e-9, f"{f}: tip vertex is not the extremity"


def test_chain_follows_the_recursion_and_folds_the_root():
    """Level-wise chain = the sequential definition G_i = G_parent · [R_i | J_i − J_parent];
    a folded root gives [R | t] · G."""
    g = torch.Generator().manual_seed(5)
    rot = Rotation.random(4 * 15, random_state=3).as_matrix().reshape(4, 15, 3, 3)
    rot = torch.as_tensor(rot, dtype=F64)
    rest = torch.randn(16, 3, generator=g, dtype=F64) * 0.05
    G = skeleton.chain_transforms(rot, rest)
    for i in range(16):
        p = skeleton.MANO_PARENTS[i]
        local = torch.eye(4, dtype=F64).repeat(4, 1, 1)
        if p < 0:
            local[:, :3, 3] = rest[0]
            expected = local
        else:
            local[:, :3, :3] = rot[:, i - 1]
            local[:, :3, 3] = rest[i] - rest[p]
            expected = G[:, p] @ local
        assert torch.allclose(G[:, i], expected, atol=1e-12), f"joint {i}"
    root_r = torch.as_tensor(Rotation.random(4, random_state=4).as_matrix(), dtype=F64)
    root_t = torch.randn(4, 3, generator=g, dtype=F64)
    root = torch.eye(4, dtype=F64).repeat(4, 1, 1)
    root[:, :3, :3], root[:, :3, 3] = root_r, root_t
    folded = skeleton.chain_transforms(rot, rest, root_r, root_t)
    assert torch.allclose(folded, root[:, None] @ G, atol=1e-12)


def test_backends_share_kinematics(official_hand):
    """The synthetic model was built on the built-in hand: same pose ⇒ same joints and tips."""
    ref = builtin.ManoBuiltinHand(surface_points=64, dtype=F64)
    pose = random_pose(ref, 8, seed=11)
    a, b = ref.forward(pose), official_hand.forward(pose)
    assert (a.keypoints - b.keypoints).abs().max() < 1e-9
    assert torch.allclose(ref.joint_limits, official_hand.joint_limits, atol=1e-9)


def test_official_penetration_proxies_fit_the_mesh(official_hand):
    hand = official_hand
    state = hand.forward(hand.make_pose(batch_size=1))
    sd = hand.signed_distance(state, state.surface_points)[0].abs()
    assert float(sd.median()) < 0.001 and float(torch.quantile(sd, 0.95)) < 0.004
    inside = hand.signed_distance(state, state.extras["joints"])  # joint centres are inside
    assert (inside < 0).all()
    far = state.surface_points[:, :10] + torch.tensor([0.0, 0.0, 0.5], dtype=F64)
    assert (hand.signed_distance(state, far) > 0.3).all()


def test_official_pca(official_hand, synthetic):
    _, arrays = synthetic
    hand = official_hand
    c = torch.randn(3, 12, dtype=F64)
    pose = hand.pca_to_pose(c)
    expected = c.numpy() @ arrays["hands_components"][:12] + arrays["hands_mean"]
    assert np.allclose(pose.numpy(), expected)
    assert torch.allclose(hand.pose_to_pca(pose, ncomps=12), c, atol=1e-8)
    assert torch.allclose(hand.pca_to_pose(c, add_mean=False), pose - hand.pca_to_pose(torch.zeros(1, 12, dtype=F64)))


def test_official_betas_change_the_shape(synthetic):
    path, arrays = synthetic
    h = official.ManoOfficialHand(path, betas=[1.0, -2.0], dtype=F64)
    state = h.forward(h.from_mano_params(torch.zeros(1, 45, dtype=F64)))
    expected = arrays["v_template"] + arrays["shapedirs"][:, :, :2] @ np.array([1.0, -2.0])
    assert np.abs(state.extras["vertices"][0].numpy() - expected).max() < 1e-12
    with pytest.raises(ValueError, match="betas"):
        official.ManoOfficialHand(path, betas=[0.0] * 11)


# ============================================================== malformed files
def _malformed(tmp_path, name, arrays, mutate):
    """Write the synthetic arrays (no chumpy objects) after ``mutate`` changed a copy."""
    arrays = dict(arrays)
    mutate(arrays)
    path = tmp_path / name
    write_pickle(path, arrays)
    return path


@pytest.fixture(scope="module")
def plain_arrays(synthetic):
    return synthetic[1]


@pytest.mark.parametrize(
    "case, mutate, message",
    [
        ("missing_key", lambda a: a.pop("weights"), "lacks the key"),
        ("wrong_shape", lambda a: a.__setitem__("weights", a["weights"][:, :15]), r"'weights' has shape \(778, 15\)"),
        ("few_vertices", lambda a: a.__setitem__("v_template", a["v_template"][:700]), "v_template"),
        ("bad_tree", lambda a: a.__setitem__("kintree_table", np.array([[4294967295] + [0] * 15, list(range(16))])), "kintree_table"),
        ("bad_faces", lambda a: a.__setitem__("f", a["f"] + 1000), "faces"),
    ],
)
def test_malformed_file_raises_description_error(tmp_path, plain_arrays, case, mutate, message):
    path = _malformed(tmp_path, f"{case}.pkl", plain_arrays, mutate)
    with pytest.raises(DescriptionError, match=message) as err:
        official.ManoOfficialHand(path)
    assert str(path) in str(err.value) and "MANO_RIGHT.pkl" in str(err.value)


def test_not_a_pickle_raises_description_error(tmp_path):
    path = tmp_path / "MANO_RIGHT.pkl"
    path.write_bytes(b"this is not a pickle at all")
    with pytest.raises(DescriptionError, match="not a readable MANO pickle") as err:
        _registry().load_hand("mano", model_path=path)
    assert str(path) in str(err.value) and "mano.is.tue.mpg.de" in str(err.value)


def test_pickle_with_foreign_classes_is_refused(tmp_path):
    import os

    path = tmp_path / "evil.pkl"
    path.write_bytes(pickle.dumps({"v_template": os.getcwd}, protocol=2))
    with pytest.raises(DescriptionError, match="refusing to load"):
        model_file.read_mano_file(path)


def test_left_hand_file_is_refused(tmp_path, plain_arrays):
    def mirror(a):
        a["v_template"] = a["v_template"] * np.array([-1.0, 1.0, 1.0])

    path = _malformed(tmp_path, "MANO_LEFT.pkl", plain_arrays, mirror)
    with pytest.raises(DescriptionError, match="MANO_LEFT"):
        official.ManoOfficialHand(path)


def test_unpickler_maps_old_module_paths():
    up = model_file.ManoUnpickler.__new__(model_file.ManoUnpickler)
    assert up.find_class("scipy.sparse.csc", "csc_matrix") is scipy.sparse.csc_matrix
    assert up.find_class("numpy.core.multiarray", "_reconstruct") is not None
    stand_in = up.find_class("chumpy.reordering", "Select")
    assert issubclass(stand_in, model_file.ChumpyStandIn)
