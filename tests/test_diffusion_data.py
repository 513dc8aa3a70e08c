"""Map pairs: the documented .npz layout, reading, resampling, batching, held-out splits."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from cmt_core.diffusion.data import (
    ARRAY_KEYS,
    InMemoryMapPairs,
    MapPairDataset,
    MapPairError,
    collate_map_pairs,
    make_map_pair,
    split_by_object,
    write_map_pair,
)
from cmt_core.diffusion.synthetic import synthetic_map_pair
from cmt_core.parts import NUM_PARTS


@pytest.fixture
def pairs_dir(tmp_path):
    root = tmp_path / "pairs"
    for i in range(4):
        pair = synthetic_map_pair(i, 96 + 8 * i)  # different sizes on purpose
        pair["target_object"] = f"obj{i // 2}"
        write_map_pair(root / f"cat{i % 2}" / f"pair{i}.npz", pair, texts=[pair["task_text"], "another way to say it"])
    (root / "manifest.json").write_text(json.dumps({"pairs": 4}))
    return root


def test_written_file_has_exactly_the_documented_keys(pairs_dir):
    path = sorted(pairs_dir.glob("**/*.npz"))[0]
    with np.load(path, allow_pickle=False) as z:
        assert set(z.files) == set(ARRAY_KEYS) | {"task_text", "target_object", "template_object"}
        assert z["template_part"].dtype == np.int64 and z["target_points"].dtype == np.float32
        assert z["task_text"].shape == (2,)


def test_directory_list_and_single_file_sources(pairs_dir):
    files = sorted(pairs_dir.glob("**/*.npz"))
    assert len(MapPairDataset(pairs_dir)) == 4  # recursive; manifest.json ignored
    assert len(MapPairDataset([str(f) for f in files[:2]])) == 2
    assert len(MapPairDataset(files[0])) == 1
    with pytest.raises(MapPairError, match="does not exist"):
        MapPairDataset(pairs_dir / "cat0" / "missing")
    (pairs_dir / "empty").mkdir()
    with pytest.raises(MapPairError, match="no .npz map pairs"):
        MapPairDataset(pairs_dir / "empty")


def test_items_have_documented_shapes_and_types(pairs_dir):
    item = MapPairDataset(pairs_dir, num_points=64)[3]
    for side in ("template", "target"):
        assert item[f"{side}_points"].shape == (64, 3) and item[f"{side}_points"].dtype == torch.float32
        assert item[f"{side}_contact"].shape == (64,)
        assert item[f"{side}_part"].dtype == torch.int64
        assert int(item[f"{side}_part"].max()) < NUM_PARTS
        assert torch.allclose(item[f"{side}_direction"].norm(dim=-1), torch.ones(64), atol=1e-5)
    assert isinstance(item["task_text"], str) and item["target_object"] == "obj1"


def test_resampling_is_seeded_by_epoch(pairs_dir):
    train = MapPairDataset(pairs_dir, num_points=64, seed=1)
    a = train[0]["target_points"]
    assert torch.equal(a, train[0]["target_points"])
    train.set_epoch(1)
    assert not torch.equal(a, train[0]["target_points"])
    evaluation = MapPairDataset(pairs_dir, num_points=64, train=False)
    b = evaluation[0]
    evaluation.set_epoch(5)
    assert torch.equal(b["target_points"], evaluation[0]["target_points"])
    assert b["task_text"] != "another way to say it"  # evaluation takes the first description


def test_resampling_keeps_point_map_correspondence(tmp_path):
    pair = synthetic_map_pair(0, 80)
    write_map_pair(tmp_path / "p.npz", pair)
    item = MapPairDataset(tmp_path, num_points=50)[0]
    for k in range(50):
        row = (pair["target_points"] == item["target_points"][k]).all(-1).nonzero()[0, 0]
        assert item["target_contact"][k] == pair["target_contact"][row]
        assert item["target_part"][k] == pair["target_part"][row]


def test_upsampling_repeats_points(tmp_path):
    write_map_pair(tmp_path / "p.npz", synthetic_map_pair(0, 40))
    item = MapPairDataset(tmp_path, num_points=64)[0]
    assert item["template_points"].shape == (64, 3)
    assert torch.equal(item["template_points"][:40], torch.as_tensor(synthetic_map_pair(0, 40)["template_points"]))


def test_collate_stacks_and_refuses_ragged(pairs_dir):
    data = MapPairDataset(pairs_dir, num_points=64)
    batch = collate_map_pairs([data[0], data[1], data[2]])
    assert batch["target_points"].shape == (3, 64, 3) and len(batch["task_text"]) == 3
    ragged = MapPairDataset(pairs_dir)
    with pytest.raises(MapPairError, match="num_points"):
        collate_map_pairs([ragged[0], ragged[1]])


def test_in_memory_pairs_behave_like_files():
    pairs = [synthetic_map_pair(i, 64) for i in range(2)]
    data = InMemoryMapPairs(pairs, num_points=32, train=False)
    assert len(data) == 2 and data[1]["target_points"].shape == (32, 3)
    assert data.object_id(0) == "synthetic-0"


@pytest.mark.parametrize(
    "change,message",
    [
        (lambda p: p.pop("target_part"), "missing keys"),
        (lambda p: p.__setitem__("target_part", torch.full((64,), 16)), "part ids"),
        (lambda p: p.__setitem__("template_contact", torch.full((64,), 1.5)), r"\[0, 1\]"),
        (lambda p: p.__setitem__("target_direction", torch.zeros(64, 3)), "zero vectors"),
        (lambda p: p.__setitem__("target_contact", torch.zeros(63)), "maps must be"),
        (lambda p: p.__setitem__("target_points", p["target_points"] * 1000), "metres"),
    ],
    ids=["missing", "part", "contact", "direction", "shape", "millimetres"],
)
def test_malformed_pairs_are_refused(tmp_path, change, message):
    pair = dict(synthetic_map_pair(0, 64))
    change(pair)
    with pytest.raises(MapPairError, match=message):
        write_map_pair(tmp_path / "bad.npz", pair)


def test_malformed_file_is_refused(tmp_path):
    np.savez(tmp_path / "bad.npz", template_points=np.zeros((4, 3), np.float32))
    with pytest.raises(MapPairError, match="missing keys"):
        MapPairDataset(tmp_path)[0]
    (tmp_path / "bad.npz").write_bytes(b"not a zip")
    with pytest.raises(MapPairError, match="not a readable"):
        MapPairDataset(tmp_path)[0]


def test_make_map_pair_validates_and_normalises():
    p = synthetic_map_pair(0, 32)
    pair = make_map_pair(
        p["template_points"], p["template_contact"], p["template_part"], p["template_direction"] * 2,
        p["target_points"], p["target_contact"], p["target_part"].numpy(), p["target_direction"],
        task_text="pour", target_object="mug",
    )
    assert torch.allclose(pair["template_direction"].norm(dim=-1), torch.ones(32), atol=1e-5)
    with pytest.raises(MapPairError, match="task_text"):
        make_map_pair(*(p[k] for k in ARRAY_KEYS), task_text="  ")


def test_split_holds_out_whole_objects(pairs_dir):
    data = MapPairDataset(pairs_dir)
    train, val = split_by_object(data, 0.5, seed=0)
    assert sorted(train + val) == [0, 1, 2, 3] and train and val
    assert not {data.object_id(i) for i in train} & {data.object_id(i) for i in val}
    assert split_by_object(data, 0.5, seed=0) == (train, val)


def test_find_pairs_in_several_folders(tmp_path):
    from cmt_core.diffusion.data import MapPairError, find_map_pair_files

    for sub in ("a", "b/c"):
        (tmp_path / sub).mkdir(parents=True)
        (tmp_path / sub / "p.npz").write_bytes(b"")
    (tmp_path / "one.npz").write_bytes(b"")
    got = find_map_pair_files([tmp_path / "a", tmp_path / "b", tmp_path / "one.npz", tmp_path / "a"])
    assert got == [tmp_path / "a" / "p.npz", tmp_path / "b" / "c" / "p.npz", tmp_path / "one.npz"]
    with pytest.raises(MapPairError, match="does not exist"):
        find_map_pair_files([tmp_path / "missing"])
