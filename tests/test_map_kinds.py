"""The map-kind table: a fourth kind of map, added by its table entry alone, goes everywhere
the three built-in maps go (codec, ObjectMaps, maps files, recovery targets and the robust
filter's input, map pairs and the transfer model's stages)."""

from __future__ import annotations

import dataclasses

import pytest
import torch
import torch.nn.functional as F

from cmt_core.maps import MAP_KINDS, MapKind, ObjectMaps, compute_maps, load_maps, map_names, part_centroids
from cmt_core.maps.kinds import extra_map_kind
from cmt_core.parts import NUM_PARTS

#: a toy one-channel map: how hard each point is pressed, in [0, 1]
PRESSURE = MapKind(
    name="pressure",
    channels=1,
    point_shape=(),
    dtype=torch.float32,
    as_input=lambda x, dtype=torch.float32: x.to(dtype)[..., None],
    encode=lambda x: x.to(torch.float32)[..., None] * 2 - 1,
    decode=lambda x0, allowed_parts=None: (((x0[..., 0] + 1) / 2).clamp(0, 1), {}),
    recon_loss=lambda out, x: F.mse_loss(out[..., 0], x.to(out.dtype)),
    carried_as_x0=lambda carried: carried * 2 - 1,
    check=lambda x: None if bool(((x >= 0) & (x <= 1)).all()) else "must lie in [0, 1]",
    tidy=lambda x: x.clamp(0, 1),
    modelled=False,
)


@pytest.fixture
def pressure():
    with extra_map_kind(PRESSURE) as kind:
        yield kind
    assert "pressure" not in MAP_KINDS


def _box_maps(b: int = 2):
    """Exact maps of a box-shaped hand touching a flat patch of points, plus a pressure map."""
    g = torch.Generator().manual_seed(0)
    xy = torch.rand(400, 2, generator=g) * 0.1 - 0.05
    points = torch.cat([xy, torch.zeros(400, 1)], -1)
    normals = torch.tensor([0.0, 0.0, 1.0]).expand(400, 3).contiguous()
    # two flat pads 4 mm above the patch: the palm on the left, the thumb tip on the right
    hand = torch.cat([torch.rand(300, 2, generator=g) * 0.04 - 0.02, torch.full((300, 1), 0.004)], -1)
    labels = torch.cat([torch.zeros(150, dtype=torch.long), torch.full((150,), 15)])
    hand = hand + torch.where(labels[:, None] == 15, torch.tensor([0.025, 0.0, 0.0]), torch.tensor([-0.025, 0.0, 0.0]))
    centres, _ = part_centroids(hand[None], labels)
    maps = compute_maps(points, normals, hand.expand(b, -1, -1), labels, centres.expand(b, -1, -1))
    pressure = (maps.contact * 1.3).clamp(max=1.2)  # a predictor overshooting [0, 1]
    return points, normals, maps, pressure


def test_the_toy_kind_is_one_table_entry(pressure):
    assert map_names() == ("contact", "part", "direction", "pressure")
    x = torch.rand(3, 11)
    x0 = pressure.encode(x)
    assert x0.shape == (3, 11, 1) and float(x0.min()) >= -1 and float(x0.max()) <= 1
    back, extras = pressure.decode(x0)
    assert torch.allclose(back, x, atol=1e-6) and extras == {}
    assert pressure.as_input(x).shape == (3, 11, pressure.channels)
    maps = ObjectMaps(x, pressure=x)
    assert torch.equal(maps.pressure, x) and torch.equal(maps["pressure"], x) and maps.names == ("contact", "pressure")
    assert torch.equal(maps[1:].pressure, x[1:]) and ObjectMaps.cat([maps, maps]).pressure.shape == (6, 11)
    with pytest.raises(ValueError, match="pressure map has shape"):
        ObjectMaps(x, pressure=x[:, :5])


def test_the_toy_kind_goes_through_save_and_load(pressure, tmp_path):
    points, normals, maps, pm = _box_maps()
    full = ObjectMaps(maps.contact, maps.part, maps.direction, pressure=pm, points=points, normals=normals)
    full.save(tmp_path / "m.npz")
    back = load_maps(tmp_path / "m.npz")
    assert torch.equal(back.pressure, pm) and back.pressure.dtype == torch.float32
    assert torch.equal(back.part, maps.part) and torch.equal(back.points, points)
    # a file with the map reads as well without the kind: the array is kept, not lost
    with_kind_gone = MAP_KINDS.pop("pressure")
    try:
        plain = load_maps(tmp_path / "m.npz")
        assert "pressure" not in plain.names
        assert torch.equal(torch.as_tensor(plain.info["pressure"]), pm)
    finally:
        MAP_KINDS["pressure"] = with_kind_gone


def test_the_toy_kind_reaches_the_recovery_targets_beside_the_filter(pressure):
    from cmt_core.recovery.from_maps import build_targets
    from types import SimpleNamespace

    points, normals, maps, pm = _box_maps()
    mask = torch.zeros(NUM_PARTS, dtype=torch.bool)
    mask[[0, 15]] = True
    hand = SimpleNamespace(dtype=torch.float32, device=torch.device("cpu"), part_mask=mask)
    with_pressure, fres = build_targets(hand, points, normals,
                                        ObjectMaps(maps.contact, maps.part, maps.direction, pressure=pm))
    without, fres0 = build_targets(hand, points, normals, ObjectMaps(maps.contact, maps.part, maps.direction))
    # tidied as its kind says, and held beside the three maps
    assert torch.equal(with_pressure.maps.pressure, pm.clamp(0, 1)) and float(pm.max()) > 1
    assert with_pressure.maps.names == ("contact", "part", "direction", "pressure")
    # the filter reads the three maps it needs: its verdict does not change
    assert torch.equal(with_pressure.reliable, without.reliable) and bool(with_pressure.reliable.any())
    assert torch.equal(fres.part_valid, fres0.part_valid) and bool(fres.part_valid[:, [0, 15]].all())
    rep = with_pressure.repeat(3)
    assert torch.equal(rep.maps.pressure, pm.clamp(0, 1).repeat_interleave(3, 0)) and rep.batch_size == 6
    bad = pm.clone()
    bad[0, 0] = float("nan")
    with pytest.raises(ValueError, match="pressure map contains NaN"):
        build_targets(hand, points, normals, ObjectMaps(maps.contact, pressure=bad))


def test_a_modelled_toy_kind_becomes_a_stage_of_the_model():
    """Registered as a modelled kind, the toy map is a fourth cascade stage, in the pair
    files and batches, in the loss and in the sampled ObjectMaps."""
    from cmt_core.diffusion.config import ModelConfig
    from cmt_core.diffusion.data import InMemoryMapPairs, collate_map_pairs
    from cmt_core.diffusion.model import CascadedTransferModel
    from cmt_core.diffusion.synthetic import synthetic_map_pair
    from cmt_core.diffusion.text import HashingTextEncoder
    from cmt_core.maps.pairs import pair_keys

    cfg = ModelConfig.tiny()
    pairs = []
    for i in range(2):
        p = dict(synthetic_map_pair(i, cfg.num_points))
        p["template_pressure"], p["target_pressure"] = p["template_contact"] * 0.5, p["target_contact"] * 0.5
        pairs.append(p)
    with extra_map_kind(dataclasses.replace(PRESSURE, modelled=True)):
        assert pair_keys()[-1] == "target_pressure"
        data = InMemoryMapPairs(pairs, num_points=cfg.num_points, train=False)
        batch = collate_map_pairs([data[0], data[1]])
        torch.manual_seed(0)
        model = CascadedTransferModel(cfg, text_encoder=HashingTextEncoder(cfg.text.dim))
        assert list(model.stages) == ["contact", "part", "direction", "pressure"]
        assert model.stages["pressure"].spec.template_maps == ("contact", "part", "direction", "pressure")
        terms = model(batch)
        assert {"pressure_recon", "pressure_diff"} <= set(terms) and torch.isfinite(terms["total"])
        out = model.sample(batch["template_points"], ObjectMaps.from_batch(batch, "template"), batch["target_points"],
                           texts=batch["task_text"], steps=2, generator=torch.Generator().manual_seed(0))
        assert out.names == ("contact", "part", "direction", "pressure")
        assert out.pressure.shape == (2, cfg.num_points) and 0 <= float(out.pressure.min()) <= float(out.pressure.max()) <= 1
    assert list(CascadedTransferModel(cfg, text_encoder=HashingTextEncoder(cfg.text.dim)).stages) == \
        ["contact", "part", "direction"]
