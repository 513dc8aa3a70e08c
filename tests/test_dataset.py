"""The dataset builder: tiny builds, interruption and resume, merge, user meshes (YCB).

The builds run without a simulator (``simulator="none"``): what is under test is the
builder's bookkeeping (determinism, resume, atomic files, manifest), and that keeps a tiny
build to a few seconds. Synthesis with a simulator is tested in ``test_synthesis.py``.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from cmt_core.errors import CmtError, MeshError

REPO = Path(__file__).resolve().parents[1]
YCB = REPO.parent / "shared" / "reference" / "objects" / "ycb"


def _registry():
    from cmt_core import build_registry

    try:
        return build_registry()
    except CmtError as exc:
        pytest.skip(f"the plugin registry cannot be built: {exc}", allow_module_level=True)


REGISTRY = _registry()


def _hand_name() -> str:
    """The most dexterous registered hand (most canonical parts, then most joints)."""
    from cmt_core.testing import load_registered_hand

    names = REGISTRY.hand_names()
    if not names:
        pytest.skip("no hand is registered")
    return sorted(names, key=lambda n: (-len(load_registered_hand(n).parts_present), -load_registered_hand(n).num_joints, n))[0]


def _builder(out, **kw):
    from cmt_core.data.dataset import DatasetBuilder

    torch.set_num_threads(1)
    kw.setdefault("simulator", "none")
    return DatasetBuilder(out, "tiny", [_hand_name()], registry=REGISTRY, progress=False, **kw)


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """One uninterrupted tiny build and its manifest."""
    out = tmp_path_factory.mktemp("tiny_a")
    outputs = []
    manifest = _builder(out, on_output=lambda kind, path: outputs.append(kind)).build()
    return out, manifest, outputs


def test_tiny_build_writes_every_output(built):
    from cmt_core.diffusion.data import ARRAY_KEYS, MapPairDataset

    out, manifest, outputs = built
    assert manifest["complete"] is True and manifest["missing"] == []
    counts = manifest["counts"]
    assert counts["items"] == 2 and counts["objects"] == 4
    assert counts["pairs"] >= 1, manifest["synthesis_yield"]
    assert counts["pairs"] == len(list((out / "pairs").rglob("*.npz")))
    for kind in ("object", "cloud", "tasks", "grasps", "maps", "pair", "item"):
        assert kind in outputs
    # the pairs are what the diffusion trainer reads, with exactly its keys
    ds = MapPairDataset(out / "pairs", train=False)
    assert len(ds) == counts["pairs"]
    sample = ds[0]
    assert set(ARRAY_KEYS) <= set(sample)
    assert sample["template_points"].shape == (512, 3) and sample["target_part"].dtype == torch.int64
    with np.load(sorted((out / "pairs").rglob("*.npz"))[0]) as z:
        assert set(z.files) == set(ARRAY_KEYS) | {"task_text", "target_object", "template_object"}
        assert z["task_text"].ndim == 1 and len(z["task_text"]) >= 5  # every paraphrase of the task
    # clouds carry the part label of every point; no temporary file is left
    with np.load(sorted((out / "clouds").rglob("*.npz"))[0]) as z:
        assert z["points"].shape == (512, 3) and z["labels"].shape == (512,)
    assert not list(out.rglob("*.tmp"))


def test_interrupted_build_resumes_to_the_same_manifest(built, tmp_path):
    out_a, manifest_a, outputs = built
    out_b = tmp_path / "tiny_b"

    class Interrupt(Exception):
        pass

    stop_after = len(outputs) // 2
    seen = []

    def hook(kind, path):
        seen.append(kind)
        if len(seen) == stop_after:
            raise Interrupt

    with pytest.raises(Interrupt):
        _builder(out_b, on_output=hook).build()
    assert not (out_b / "manifest.json").exists()
    assert not list(out_b.rglob("*.tmp")), "an interruption leaves no half-written file"
    resumed = []
    manifest_b = _builder(out_b, on_output=lambda kind, path: resumed.append(kind)).build()
    assert manifest_b == manifest_a
    assert len(resumed) < len(outputs), "finished outputs are kept, not redone"
    # the files themselves are the same
    files_a = sorted(p.relative_to(out_a) for p in out_a.rglob("*") if p.is_file())
    files_b = sorted(p.relative_to(out_b) for p in out_b.rglob("*") if p.is_file())
    assert files_a == files_b
    for rel in files_a:
        if rel.suffix == ".npz" and rel.parts[0] == "pairs":
            with np.load(out_a / rel) as za, np.load(out_b / rel) as zb:
                for key in za.files:
                    assert np.array_equal(za[key], zb[key]), (rel, key)


def test_a_fresh_object_is_used_as_its_file_holds_it(tmp_path):
    """A build that writes an object and one that finds it written use the same vertices
    (the file stores float32), so a resumed build samples the same clouds."""
    from cmt_core.data.categories.labelled import load_labelled

    builder = _builder(tmp_path / "fresh")
    inst = next(iter(builder.instances.values()))[0]
    path = builder.ensure_object(inst)
    on_disk = load_labelled(path).mesh
    assert np.array_equal(np.asarray(inst.labelled().mesh.vertices), np.asarray(on_disk.vertices))
    assert np.array_equal(np.asarray(inst.labelled().mesh.faces), np.asarray(on_disk.faces))


def test_merge_and_repair_give_the_same_manifest(built, tmp_path):
    from cmt_core.data.dataset import merge

    out_a, manifest_a, _ = built
    copy = tmp_path / "copy"
    shutil.copytree(out_a, copy)
    (copy / "manifest.json").unlink()
    assert merge(copy, registry=REGISTRY) == manifest_a
    # a corrupt output is detected (it does not validate) and rebuilt
    maps = sorted((copy / "maps").rglob("*.npz"))[0]
    maps.write_bytes(b"not an npz")
    item = sorted((copy / "items").glob("*.json"))[0]
    item.unlink()
    assert _builder(copy).build() == manifest_a
    with np.load(maps) as z:
        assert z["contact"].ndim == 2


def test_shards_partition_the_plan():
    from cmt_core.data.dataset import parse_shard

    b = _builder(Path("unused"))
    plan = [it.id for it in b.plan()]
    assert len(plan) == len(set(plan)) == 2
    shards = [[it for i, it in enumerate(plan) if i % 2 == k] for k in range(2)]
    assert sorted(shards[0] + shards[1]) == sorted(plan) and not set(shards[0]) & set(shards[1])
    assert parse_shard("1/2") == (1, 2)
    for bad in ("2/2", "a/b", "1/0"):
        with pytest.raises(CmtError, match="shard"):
            parse_shard(bad)


def test_bad_input_is_refused_before_anything_is_written(tmp_path, built):
    from cmt_core.data.categories import UnknownCategoryError
    from cmt_core.data.dataset import DatasetBuilder
    from cmt_core.errors import UnknownHandError
    from cmt_core.synthesis.errors import DatasetError

    with pytest.raises(UnknownCategoryError, match="known categories"):
        _builder(tmp_path / "x", categories=["spaceship"])
    with pytest.raises(UnknownHandError):
        DatasetBuilder(tmp_path / "x", "tiny", ["no_such_hand"], registry=REGISTRY)
    with pytest.raises(DatasetError, match="profile"):
        DatasetBuilder(tmp_path / "x", "huge", [_hand_name()], registry=REGISTRY)
    assert not (tmp_path / "x").exists()
    out_a, _, _ = built
    with pytest.raises(DatasetError, match="other settings"):
        _builder(out_a, seed=1).build()


# ----------------------------------------------------------------------------- user meshes
def test_user_mesh_labels_and_units(tmp_path):
    import trimesh

    from cmt_core.data.user_meshes import load_user_object, scan_user_meshes

    mug = trimesh.creation.cylinder(radius=0.04, height=0.1, sections=24)
    (tmp_path / "mug").mkdir()
    mug.export(tmp_path / "mug" / "a.obj")
    top = np.nonzero(mug.triangles_center[:, 2] > 0.049)[0].tolist()
    (tmp_path / "mug" / "a.json").write_text(json.dumps({"parts": {"rim": top}, "num_faces": len(mug.faces)}))
    obj = load_user_object(tmp_path / "mug" / "a.obj", root=tmp_path)
    assert obj.category == "mug" and obj.labelled
    assert [t.name for t in obj.tasks] == ["pinch_rim"], "the built-in mug tasks whose parts it has"
    assert obj.labelled_mesh().present_parts() == ("rim", "other")
    big = mug.copy()
    big.apply_scale(1000.0)
    (tmp_path / "mm").mkdir()
    big.export(tmp_path / "mm" / "b.stl")
    with pytest.raises(MeshError, match="millimetres"):
        [o.load_mesh() for o in scan_user_meshes(tmp_path) if o.category == "mm"]
    (tmp_path / "mug" / "a.json").write_text(json.dumps({"part_names": ["x"], "face_labels": [0, 5]}))
    with pytest.raises(MeshError, match="part_names"):
        load_user_object(tmp_path / "mug" / "a.obj", root=tmp_path)


@pytest.mark.skipif(not YCB.is_dir(), reason="../shared/reference/objects/ycb is not present")
def test_ycb_meshes_become_category_instances(tmp_path):
    """The real YCB scans (metres): categories from folders, task-free grasps, a tiny build."""
    from cmt_core.data.user_meshes import group_by_category, scan_user_meshes

    groups = group_by_category(scan_user_meshes(YCB))
    assert len(groups["cups"]) == 3 and "mug" in groups and "hammer" in groups
    assert all(not o.tasks for objs in groups.values() for o in objs), "YCB has no part labels: task-free"
    for o in groups["mug"] + groups["cups"]:
        assert 0.03 < float(np.max(o.load_mesh().extents)) < 0.4  # metres, accepted as they are
    # a two-instance category: the first is the template, the second a target
    root = tmp_path / "ycb"
    for name in ("065-a_cups", "065-d_cups"):
        (root / name).mkdir(parents=True)
        (root / name / "nontextured.stl").symlink_to(YCB / name / "nontextured.stl")
    manifest = _builder(tmp_path / "out", user_meshes=root).build()
    assert manifest["complete"] and manifest["counts"]["objects"] == 2
    assert [r["task"] for r in manifest["items"]] == ["any"]
    assert manifest["counts"]["template_grasps"] >= 1, manifest["synthesis_yield"]


def test_pairs_are_every_ordered_pair_of_carried_versions(built):
    """Each template grasp's versions are the template's own grasp and the target grasps
    carried from it; the item holds one pair for every ordered pair of distinct versions, and
    target grasps synthesised afresh are listed as excluded, never paired."""
    from cmt_core.grasp_file import load_grasp_file

    out, manifest, _ = built
    assert manifest["counts"]["pairs"] >= 1
    for rec in manifest["items"]:
        if "template" not in rec:
            continue
        k_template = rec["template"]["kept"]
        versions = {k: {rec["template"]["object"]} for k in range(k_template)}
        excluded = []
        for t in rec["targets"]:
            if "grasps" not in t:
                continue
            for g in load_grasp_file(out / t["grasps"]).grasps:
                k, source = int(g.metrics["template_grasp"]), g.metrics["source"]
                if source == "carried":
                    versions[k].add(t["object"])
                else:
                    excluded.append((t["object"], k, source))
        expected = {(a, b, k) for k, vs in versions.items() for a in vs for b in vs if a != b}
        got = {(p["template"], p["target"], p["template_grasp"]) for p in rec["pairs"]}
        assert got == expected and len(rec["pairs"]) == len(expected)
        assert all(p["source"] == "carried" for p in rec["pairs"])
        assert sorted(excluded) == sorted((e["target"], e["template_grasp"], e["source"]) for e in rec["excluded"])
        for p in rec["pairs"]:
            with np.load(out / p["file"]) as z:
                assert str(z["template_object"]).endswith(p["template"]) and str(z["target_object"]).endswith(p["target"])
    both_ways = [p for rec in manifest["items"] for p in rec["pairs"] if p["template"] != f"{rec['category']}_0000"]
    assert both_ways, "a target instance serves as the template of the others too"
