"""Importing DexGraspNet and DexGraspBench grasps: safe loading, the MJCF reader, the joint
mapping against their hand models, and imported files that the rest of cmt reads."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from cmt_core.importers import UnsafePickleError, import_dexgraspbench, import_dexgraspnet, load_npy
from cmt_core.importers.common import euler_sxyz
from cmt_core.importers.conventions import (
    derive_mapping,
    fk_disagreement,
    load_mapping,
    random_source_poses,
)
from cmt_core.importers.mjcf import MjcfModel

DGN_OBJECT = "sem-Bottle-437678d4bc6be981c8724d5673a063a6"
DGN_MJCF = "grasps/dexgraspnet/grasp_generation/mjcf/shadow_hand_wrist_free.xml"
DGB_MJCF = "grasps/dexgraspbench/assets/hand/shadow/right_hand.xml"


@pytest.fixture(scope="module")
def hand():
    from cmt_core import build_registry

    return build_registry().load_hand("shadowhand", dtype=torch.float64)


class _RunsCode:
    """Pickles as a call of os.system: loading it with plain pickle would run the command."""

    def __init__(self, marker: Path):
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def _evil_npy(path: Path, marker: Path) -> Path:
    arr = np.empty(1, dtype=object)
    arr[0] = {"qpos": _RunsCode(marker), "scale": 0.1}
    np.save(path, arr, allow_pickle=True)
    return path


# ---------------------------------------------------------------------- safe loading
def test_malicious_npy_is_refused_and_runs_nothing(tmp_path):
    marker = tmp_path / "ran"
    evil = _evil_npy(tmp_path / "evil.npy", marker)
    with pytest.raises(UnsafePickleError, match="posix.system|os.system|nt.system"):
        load_npy(evil)
    assert not marker.exists()


def test_malicious_npy_through_the_command_line(tmp_path):
    marker = tmp_path / "ran"
    (tmp_path / "dataset").mkdir()
    evil = _evil_npy(tmp_path / "dataset" / "evil.npy", marker)
    (tmp_path / "meshdata" / "evil" / "coacd").mkdir(parents=True)
    _box_obj(tmp_path / "meshdata" / "evil" / "coacd" / "decomposed.obj")
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "cmt_core.cli", "import", "dexgraspnet", str(evil), "--out", str(out)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1
    lines = [l for l in proc.stderr.splitlines() if l.strip() and "vulkan" not in l.lower()]
    assert len(lines) == 1 and "refused" in lines[0], proc.stderr
    assert not marker.exists()
    assert not out.exists() or not any(out.iterdir())


def test_safe_loader_reads_what_numpy_writes(tmp_path):
    grasps = [{"qpos": {"a": 0.5, "b": -1.25}, "scale": np.float64(0.08)}, {"qpos": {"a": 1.0}, "scale": 0.1}]
    arr = np.empty(len(grasps), dtype=object)
    arr[:] = grasps
    np.save(tmp_path / "g.npy", arr, allow_pickle=True)
    assert load_npy(tmp_path / "g.npy") == grasps
    one = {"grasp_qpos": np.arange(29, dtype=np.float32), "obj_scale": np.float64(0.06), "obj_path": "x"}
    np.save(tmp_path / "d.npy", one, allow_pickle=True)
    got = load_npy(tmp_path / "d.npy")
    assert np.array_equal(got["grasp_qpos"], one["grasp_qpos"]) and got["grasp_qpos"].dtype == np.float32
    assert got["obj_scale"] == 0.06 and got["obj_path"] == "x"
    np.save(tmp_path / "plain.npy", np.eye(3))
    assert np.array_equal(load_npy(tmp_path / "plain.npy"), np.eye(3))


def test_safe_loader_refuses_other_classes(tmp_path):
    from collections import OrderedDict

    arr = np.empty(1, dtype=object)
    arr[0] = OrderedDict(a=1)
    np.save(tmp_path / "od.npy", arr, allow_pickle=True)
    with pytest.raises(UnsafePickleError, match="collections.OrderedDict"):
        load_npy(tmp_path / "od.npy")
    (tmp_path / "junk.npy").write_bytes(b"not a numpy file")
    with pytest.raises(Exception, match="not a .npy file"):
        load_npy(tmp_path / "junk.npy")


# ---------------------------------------------------------------------- the MJCF reader
MJCF = """<mujoco><compiler angle="degree"/>
<default><default class="bend"><joint axis="1 0 0" range="0 90"/></default></default>
<worldbody><body name="base" pos="0 0 0.1">
  <body name="link" pos="0 0 0.05" euler="0 0 90"><joint name="j1" class="bend"/>
    <site name="tip" pos="0 0 0.04"/>
    <body name="end" pos="0 0 0.04" quat="0.70710678 0 0.70710678 0"><joint name="j2" axis="0 1 0" pos="0 0 0.01"/></body>
  </body></body></worldbody></mujoco>"""


def test_mjcf_reader_places_bodies(tmp_path):
    path = tmp_path / "m.xml"
    path.write_text(MJCF)
    m = MjcfModel(path)
    assert m.joint_names == ["j1", "j2"]
    assert m.joints[0].range == pytest.approx((0.0, np.pi / 2))  # degrees read as degrees, class default used
    F = m.forward({"j1": np.pi / 2})
    link = F[1]
    assert link[:3, 3] == pytest.approx([0, 0, 0.15])
    # link frame: yawed 90°, then bent 90° about its own x (which is world y): its z points along -x... world
    tip = link[:3, :3] @ m.bodies[1].points["site:tip"] + link[:3, 3]
    assert tip == pytest.approx([0.04, 0.0, 0.15], abs=1e-9)
    # a hinge with an anchor off the body origin turns about that anchor
    F2 = m.forward({"j2": 0.3})
    anchor0 = F[2][:3, :3] @ m.joints[1].pos + F[2][:3, 3]
    frames = m.joint_frames({"j1": np.pi / 2, "j2": 0.3})
    assert frames["j2"][0] == pytest.approx(anchor0, abs=1e-9)
    assert not np.allclose(F2[2], m.forward()[2])


def test_euler_convention_is_static_xyz():
    from scipy.spatial.transform import Rotation

    angles = (0.3, -1.1, 2.0)
    assert euler_sxyz(*angles) == pytest.approx(Rotation.from_euler("xyz", angles).as_matrix())


# ---------------------------------------------------------------------- mapping against their models
@pytest.mark.parametrize("dataset,mjcf", [("dexgraspnet", DGN_MJCF), ("dexgraspbench", DGB_MJCF)])
def test_forward_kinematics_agree(reference_dir, hand, dataset, mjcf):
    """Their FK (their MJCF, cmt's reader) and cmt's FK through the recorded table agree on
    every link origin and fingertip within 1 mm over random poses. DexGraspNet's hand model
    puts the little finger's knuckle 1.7 mm from where the ShadowHand has it (DexGraspBench's
    MuJoCo Menagerie model and cmt agree on it to 0.1 mm), which no joint value can undo:
    that finger is held to 2.2 mm."""
    path = reference_dir / mjcf
    if not path.is_file():
        pytest.skip(f"{path} is not present")
    model = MjcfModel(path)
    mapping = load_mapping(dataset)
    report = fk_disagreement(model, mapping, hand, random_source_poses(model, 60, seed=3))
    little = {k: v for k, v in {**report["links"], **report["fingertips"]}.items() if "lf" in k.lower() and "metacarpal" not in k}
    others = {k: v for k, v in {**report["links"], **report["fingertips"]}.items() if k not in little}
    assert len(report["fingertips"]) == 5
    assert max(others.values()) < 1e-3, others
    limit = 2.2e-3 if dataset == "dexgraspnet" else 1e-3
    assert max(little.values()) < limit, little
    if dataset == "dexgraspnet":
        assert min(little.values()) > 1.2e-3  # the model difference is real, not a mapping error


@pytest.mark.parametrize("dataset,mjcf", [("dexgraspnet", DGN_MJCF), ("dexgraspbench", DGB_MJCF)])
def test_derivation_reproduces_the_recorded_table(reference_dir, hand, dataset, mjcf):
    path = reference_dir / mjcf
    if not path.is_file():
        pytest.skip(f"{path} is not present")
    derived = derive_mapping(MjcfModel(path), hand, dataset)
    recorded = load_mapping(dataset)
    for name, rule in recorded.joints.items():
        got = derived.joints[name]
        assert got.get("source") == rule.get("source") and got.get("sign") == rule.get("sign"), name
        if "offset" in rule:
            assert got["offset"] == pytest.approx(rule["offset"], abs=2e-4)
    assert np.allclose(derived.root, recorded.root, atol=1e-5)


def test_table_is_not_a_name_match():
    """Names that look alike are different joints: the tables pair by kinematics."""
    dgn = load_mapping("dexgraspnet").joints
    assert dgn["FFJ4"]["source"] == "robot0:FFJ3" and dgn["FFJ4"]["sign"] == -1.0  # spread, opposite axis
    assert dgn["FFJ1"]["source"] == "robot0:FFJ0"
    assert dgn["THJ1"]["source"] == "robot0:THJ0" and dgn["THJ1"]["sign"] == -1.0
    assert dgn["WRJ1"] == {"value": 0.0} and dgn["WRJ2"] == {"value": 0.0}  # their hand has no wrist
    dgb = load_mapping("dexgraspbench").joints
    assert dgb["THJ2"]["source"] == "rh_THJ2" and dgb["LFJ5"]["source"] == "rh_LFJ5"


# ---------------------------------------------------------------------- importing
def _box_obj(path: Path, half=(0.02, 0.03, 0.05)) -> Path:
    x, y, z = half
    v = [(sx * x, sy * y, sz * z) for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]
    faces = [(1, 3, 4, 2), (5, 6, 8, 7), (1, 2, 6, 5), (3, 7, 8, 4), (1, 5, 7, 3), (2, 4, 8, 6)]
    lines = ["o piece0"] + [f"v {a} {b} {c}" for a, b, c in v] + [f"f {a} {b} {c}\nf {a} {c} {d}" for a, b, c, d in faces]
    # a second convex piece on top: a two-body OBJ like CoACD writes
    lines += ["o piece1"] + [f"v {a} {b} {c + 2 * z}" for a, b, c in v]
    lines += [f"f {a + 8} {b + 8} {c + 8}\nf {a + 8} {c + 8} {d + 8}" for a, b, c, d in faces]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n")
    return path


def _their_dgn_entry(mapping, T_cmt: np.ndarray, joints: dict[str, float], scale: float) -> dict:
    from scipy.spatial.transform import Rotation

    T = T_cmt @ np.linalg.inv(mapping.root)
    rx, ry, rz = Rotation.from_matrix(T[:3, :3]).as_euler("xyz")
    qpos = {"WRJTx": T[0, 3], "WRJTy": T[1, 3], "WRJTz": T[2, 3], "WRJRx": rx, "WRJRy": ry, "WRJRz": rz}
    for name, rule in mapping.joints.items():
        if "source" in rule:
            qpos[rule["source"]] = (joints[name] - rule["offset"]) / rule["sign"]
    return {"qpos": {k: float(v) for k, v in qpos.items()}, "scale": np.float64(scale)}


def test_dexgraspnet_import_round_trips(tmp_path, hand):
    """A grasp written in DexGraspNet's convention comes back as the same cmt grasp."""
    from cmt_core.grasp_file import load_grasp_file
    from scipy.spatial.transform import Rotation

    mapping = load_mapping("dexgraspnet")
    rng = np.random.default_rng(0)
    lo, hi = hand.joint_limits.numpy()
    truth = []
    entries = []
    for k, scale in enumerate((0.08, 0.08, 0.12)):
        T = np.eye(4)
        T[:3, :3] = Rotation.random(random_state=k).as_matrix()
        T[:3, 3] = rng.uniform(-0.1, 0.1, 3)
        q = dict(zip(hand.joint_names, rng.uniform(lo, hi)))
        q["WRJ1"] = q["WRJ2"] = 0.0
        truth.append((T, q))
        entries.append(_their_dgn_entry(mapping, T, q, scale))
    arr = np.empty(len(entries), dtype=object)
    arr[:] = entries
    (tmp_path / "data" / "dataset").mkdir(parents=True)
    npy = tmp_path / "data" / "dataset" / "sem-Thing-1.npy"
    np.save(npy, arr, allow_pickle=True)
    _box_obj(tmp_path / "data" / "meshdata" / "sem-Thing-1" / "coacd" / "decomposed.obj")
    report = import_dexgraspnet(npy, tmp_path / "out", hand=hand)
    assert [f.name for f in report.files] == ["sem-Thing-1_scale0.080.json", "sem-Thing-1_scale0.120.json"]
    first = load_grasp_file(report.files[0])
    assert first.object_scale == pytest.approx(0.08) and first.object_path().is_file()
    assert first.extra["source"]["dataset"] == "dexgraspnet"
    raw = json.loads(report.files[0].read_text())
    assert [g["source"]["index"] for g in raw["grasps"]] == [0, 1]
    poses = first.poses(hand)
    for i in range(2):
        T, q = truth[i]
        R = hand.root_transform(poses[i : i + 1])[0].numpy()
        assert R == pytest.approx(T, abs=1e-6)
        got = hand.joints_to_dict(poses[i, 9:])
        assert all(abs(got[n] - q[n]) < 1e-6 for n in hand.joint_names)


def test_dexgraspbench_import_expresses_the_hand_in_the_object_frame(tmp_path, hand):
    from cmt_core.grasp_file import load_grasp_file
    from scipy.spatial.transform import Rotation

    mapping = load_mapping("dexgraspbench")
    T_cmt = np.eye(4)
    T_cmt[:3, 3] = [0.0, -0.1, 0.02]
    T_obj = np.eye(4)
    T_obj[:3, :3] = Rotation.from_euler("z", 0.7).as_matrix()
    T_obj[:3, 3] = [0.3, 0.1, 0.05]
    their_world = T_obj @ T_cmt @ np.linalg.inv(mapping.root)
    wxyz = np.roll(Rotation.from_matrix(their_world[:3, :3]).as_quat(), 1)
    joints = np.full(22, 0.2)
    qpos = np.concatenate([their_world[:3, 3], wxyz, joints]).astype(np.float32)
    obj_wxyz = np.roll(Rotation.from_matrix(T_obj[:3, :3]).as_quat(), 1)
    entry = {"obj_pose": np.concatenate([T_obj[:3, 3], obj_wxyz]), "obj_scale": np.float64(0.1), "obj_path": "assets/thing",
             "pregrasp_qpos": qpos, "grasp_qpos": qpos, "squeeze_qpos": qpos}
    (tmp_path / "graspdata" / "thing" / "scale010").mkdir(parents=True)
    for i in range(2):
        np.save(tmp_path / "graspdata" / "thing" / "scale010" / f"{i}.npy", entry, allow_pickle=True)
    _box_obj(tmp_path / "assets" / "thing" / "mesh" / "coacd.obj")
    report = import_dexgraspbench(tmp_path / "graspdata", tmp_path, tmp_path / "out", hand=hand)
    assert report.grasps == 2 and len(report.files) == 1
    gs = load_grasp_file(report.files[0])
    R = hand.root_transform(gs.poses(hand)[:1])[0].numpy()
    assert R == pytest.approx(T_cmt, abs=1e-5)  # float32 positions in their file
    raw = json.loads(report.files[0].read_text())
    assert set(raw["grasps"][0]["poses"]) == {"pregrasp", "squeeze"}
    rule = mapping.joints["THJ2"]
    assert raw["grasps"][0]["joints"]["THJ2"] == pytest.approx(rule["sign"] * 0.2 + rule["offset"], abs=1e-6)


def test_imported_reference_files(reference_dir, hand, tmp_path):
    """The shared DexGraspNet and DexGraspBench grasps import, one file per scale, and sit on
    their objects (the conventions are right: little penetration, fingertips on the surface)."""
    from cmt_core.sim.object_mesh import load_object_mesh
    from cmt_core.grasp_file import load_grasp_file
    from cmt_core.sim.object_geometry import ObjectGeometry

    npy = reference_dir / "grasps" / "dexgraspnet" / "data" / "dataset" / f"{DGN_OBJECT}.npy"
    bench = reference_dir / "grasps" / "dexgraspbench"
    if not npy.is_file() or not bench.is_dir():
        pytest.skip("reference grasps are not present")
    dgn = import_dexgraspnet(npy, tmp_path / "dgn", hand=hand)
    assert len(dgn.files) == 5 and dgn.grasps == 248
    dgb = import_dexgraspbench(bench / "output", bench, tmp_path / "dgb", hand=hand)
    assert len(dgb.files) == 4 and dgb.grasps == 80 and dgb.clamped_grasps == 0
    for f in (dgn.files[2], dgb.files[2]):
        gs = load_grasp_file(f)
        poses = gs.poses(hand)[:6]
        geo = ObjectGeometry(load_object_mesh(gs))
        st = hand.forward(poses.to(hand.dtype))
        pen = [geo.measure(hand, st, i)["penetration"] for i in range(6)]
        assert np.median(pen) < 3e-3
        tips = [np.sort(np.abs(geo.query(st.keypoints[i, :5].numpy()).distance))[:2].mean() for i in range(6)]
        assert np.median(tips) < 5e-3


def test_imported_files_are_first_class(tmp_path, hand):
    """cmt evaluate and cmt maps read an imported file as it is."""
    test_dexgraspnet_import_round_trips(tmp_path, hand)
    f = tmp_path / "out" / "sem-Thing-1_scale0.120.json"
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    ev = subprocess.run([sys.executable, "-m", "cmt_core.cli", "evaluate", "--grasps", str(f), "--simulator", "geometry",
                         "--protocol", "six_directions", "--no-progress", "--json"], capture_output=True, text=True, timeout=300, env=env)
    assert ev.returncode == 0, ev.stderr
    assert json.loads(ev.stdout)["summary"]["grasps"] == 1
    mp = subprocess.run([sys.executable, "-m", "cmt_core.cli", "maps", "--grasps", str(f), "--out", str(tmp_path / "m.npz"),
                         "--points", "256"], capture_output=True, text=True, timeout=300, env=env)
    assert mp.returncode == 0, mp.stderr
    assert np.load(tmp_path / "m.npz")["contact"].shape == (1, 256)
