"""Contact, part and direction maps (cmt_core.maps)."""

from __future__ import annotations

import math
from types import SimpleNamespace

import pytest
import torch
import trimesh

import cmt_core.maps.contact as contact_module
from cmt_core.maps import (
    CONTACT_SIGMA,
    aligned_distance,
    compute_maps,
    contact_from_distance,
    contact_map,
    direction_map,
    maps_from_hand,
    part_centroids,
    part_map,
    part_one_hot,
)
from cmt_core.objects import ObjectCloud
from cmt_core.parts import NUM_PARTS

torch.manual_seed(0)


def fibonacci_sphere(n: int) -> torch.Tensor:
    i = torch.arange(n, dtype=torch.float64) + 0.5
    phi = torch.arccos(1 - 2 * i / n)
    th = math.pi * (1 + 5**0.5) * i
    return torch.stack([torch.cos(th) * torch.sin(phi), torch.sin(th) * torch.sin(phi), torch.cos(phi)], 1)


def sphere_part(centre, radius=0.01, spacing=0.003) -> torch.Tensor:
    n = int(round(4 * math.pi * radius**2 / spacing**2))
    return torch.as_tensor(centre, dtype=torch.float64) + radius * fibonacci_sphere(n)


@pytest.fixture(scope="module")
def box() -> ObjectCloud:
    return ObjectCloud.from_mesh(trimesh.creation.box((0.10, 0.06, 0.04)), 1024, seed=0)


def three_part_hand(obj: ObjectCloud):
    """Fingertip spheres (parts 3, 6, 15) touching the box's top, side and bottom."""
    centres = [(0.0, 0.0, 0.02 + 0.01), (0.05 + 0.01, 0.0, 0.0), (0.0, 0.0, -0.02 - 0.01)]
    parts = [3, 6, 15]
    pts = [sphere_part(c) for c in centres]
    labels = torch.cat([torch.full((len(p),), j) for p, j in zip(pts, parts)])
    return torch.cat(pts), labels, torch.tensor(centres, dtype=torch.float64), parts


def test_shapes_ranges_and_unit_directions(box):
    hand, labels, _, parts = three_part_hand(box)
    hands = torch.stack([hand, hand + 0.005, hand - 0.004])  # B = 3
    maps = compute_maps(box.points.double(), box.normals.double(), hands, labels)
    n = box.num_points
    assert maps.contact.shape == (3, n) and maps.part.shape == (3, n) and maps.direction.shape == (3, n, 3)
    assert maps.distance.shape == (3, n) and maps.part.dtype == torch.int64
    assert (maps.contact >= 0).all() and (maps.contact <= 1).all()
    assert set(maps.part.unique().tolist()) <= set(parts)
    assert torch.allclose(maps.direction.norm(dim=-1), torch.ones(3, n, dtype=torch.float64), atol=1e-9)


def test_contact_is_one_at_touch_and_zero_far_away(box):
    hand, labels, centres, _ = three_part_hand(box)
    maps = compute_maps(box.points.double(), box.normals.double(), hand[None], labels)
    pts = box.points.double()
    # the object point nearest each fingertip's touching point
    for touch in (torch.tensor([0.0, 0.0, 0.02]), torch.tensor([0.05, 0.0, 0.0]), torch.tensor([0.0, 0.0, -0.02])):
        i = int((pts - touch.double()).norm(dim=1).argmin())
        assert maps.contact[0, i] > 0.9
    # object points 2 cm or more from every fingertip surface
    gap = ((pts[:, None, :] - centres[None]).norm(dim=-1) - 0.01).min(dim=1).values
    assert (gap >= 0.02).sum() > 100
    assert maps.contact[0, gap >= 0.02].max() < 0.02


def test_contact_function_constants():
    d = torch.tensor([0.0, 0.003, 0.010, 0.020])
    c = contact_from_distance(d)
    assert c[0] == 1 and c[1] > 0.9 and abs(float(c[2]) - math.exp(-1)) < 1e-6 and c[3] < 0.02
    assert CONTACT_SIGMA == 0.010
    assert (torch.diff(contact_from_distance(torch.linspace(0, 0.05, 100))) < 0).all()  # monotone


def test_sampled_fingertip_contacts_read_close_to_one():
    """The measurement behind σ and γ, on a generated sphere object: the in-contact points
    of a fingertip sampled every 3 mm read c ≥ 0.9 (median) and ≥ 0.75 (90th percentile)."""
    obj = ObjectCloud.from_mesh(trimesh.creation.icosphere(4, 0.04), 1024, seed=0)
    pts, nrm = obj.points.double(), obj.normals.double()
    values = []
    gen = torch.Generator().manual_seed(0)
    for _ in range(8):
        i = int(torch.randint(len(pts), (1,), generator=gen))
        centre = pts[i] + 0.01 * nrm[i]
        rot, _ = torch.linalg.qr(torch.randn(3, 3, generator=gen, dtype=torch.float64))
        hand = centre + 0.01 * fibonacci_sphere(140) @ rot
        c = contact_map(pts, nrm, hand[None])[0]
        true = (pts - centre).norm(dim=1) - 0.01
        values.append(c[true.abs() <= 0.002])
    values = torch.cat(values)
    assert float(values.median()) >= 0.9
    assert float(torch.quantile(values, 0.1)) >= 0.75


def test_far_side_of_a_thin_plate_gets_little_contact():
    plate = ObjectCloud.from_mesh(trimesh.creation.box((0.1, 0.1, 0.003)), 2048, seed=0)
    hand = sphere_part((0.0, 0.0, 0.0015 + 0.01))  # touching the top face
    pts, nrm = plate.points.double(), plate.normals.double()
    c = contact_map(pts, nrm, hand[None])[0]
    near = (pts[:, :2].norm(dim=1) < 0.004)
    top, bottom = near & (nrm[:, 2] > 0.9), near & (nrm[:, 2] < -0.9)
    assert top.any() and bottom.any()
    assert c[top].max() > 0.9 and c[bottom].max() < 0.1


def test_gradients_are_finite_and_pull_the_hand_in(box):
    hand, labels, _, _ = three_part_hand(box)
    hand = hand.clone()
    hand[0] = box.points[0].double()  # a hand point exactly on an object point
    hand = (hand + torch.tensor([0.0, 0.0, 0.004], dtype=torch.float64)).requires_grad_(True)
    centres, _ = part_centroids(hand[None], labels)
    maps = compute_maps(box.points.double(), box.normals.double(), hand[None], labels, centres)
    (grad,) = torch.autograd.grad(maps.contact.sum(), hand, retain_graph=True)
    assert torch.isfinite(grad).all() and grad.abs().sum() > 0
    # the top fingertip is lifted by 4 mm: contact grows as it comes down (−z)
    assert grad[labels == 3, 2].sum() < 0
    (grad,) = torch.autograd.grad(maps.direction[..., 0].sum(), hand)
    assert torch.isfinite(grad).all() and grad.abs().sum() > 0


def test_batched_maps_equal_one_pose_at_a_time(box):
    hand, labels, _, _ = three_part_hand(box)
    hands = torch.stack([hand, hand + torch.tensor([0.0, 0.01, 0.0], dtype=torch.float64)])
    both = compute_maps(box.points.double(), box.normals.double(), hands, labels)
    for b in range(2):
        one = compute_maps(box.points.double(), box.normals.double(), hands[b], labels)
        assert torch.allclose(both.contact[b], one.contact[0]) and torch.equal(both.part[b], one.part[0])
        assert torch.allclose(both.direction[b], one.direction[0])
    # object points given per pose give the same as shared ones
    per_pose = compute_maps(box.points.double().expand(2, -1, -1), box.normals.double().expand(2, -1, -1), hands, labels)
    assert torch.allclose(per_pose.contact, both.contact)


def test_blocked_search_equals_brute_force(box, monkeypatch):
    hand, labels, _, _ = three_part_hand(box)
    hands = torch.stack([hand, hand * 1.3])
    pts, nrm = box.points.double(), box.normals.double()
    monkeypatch.setattr(contact_module, "SEARCH_BLOCK", 100_000)  # many small blocks
    dist, idx = aligned_distance(pts, nrm, hands)
    diff = hands[:, None, :, :] - pts[None, :, None, :]
    r = diff.norm(dim=-1)
    cos = (diff * nrm[None, :, None, :]).sum(-1) / r
    brute = (r * torch.exp(1.0 * (1 - cos))).min(dim=-1)
    assert torch.allclose(dist, brute.values, atol=1e-12)


def test_part_map_and_directions_point_at_part_centres(box):
    hand, labels, centres, parts = three_part_hand(box)
    maps = compute_maps(box.points.double(), box.normals.double(), hand[None], labels)
    pts = box.points.double()
    assert torch.equal(maps.part[0], labels[maps.nearest[0]])
    part_centres, mask = part_centroids(hand[None], labels)
    assert mask.sum() == 3 and torch.allclose(part_centres[0, parts], centres, atol=1e-3)
    # the ray o + t·d passes through the centre of the point's part
    target = part_centres[0, maps.part[0]]
    cross = torch.linalg.cross(maps.direction[0], target - pts, dim=-1).norm(dim=-1)
    along = (maps.direction[0] * (target - pts)).sum(-1)
    assert cross.max() < 1e-9 and (along > 0).all()


def test_direction_of_a_point_at_its_part_centre_is_its_normal():
    pts = torch.tensor([[0.0, 0.0, 0.0], [0.01, 0.0, 0.0]])
    normals = torch.tensor([[0.0, 1.0, 0.0], [0.0, 1.0, 0.0]])
    centres = torch.zeros(1, NUM_PARTS, 3)
    d = direction_map(pts, torch.tensor([[0, 0]]), centres, normals)
    assert torch.allclose(d[0, 0], normals[0]) and torch.allclose(d[0, 1], torch.tensor([-1.0, 0, 0]))


def test_part_mask_and_label_checks(box):
    hand, labels, _, _ = three_part_hand(box)
    mask = torch.zeros(NUM_PARTS, dtype=torch.bool)
    mask[[3, 6]] = True  # part 15 declared absent
    with pytest.raises(ValueError, match="part_mask"):
        compute_maps(box.points, box.normals, hand[None].float(), labels, part_mask=mask)
    with pytest.raises(ValueError, match="part labels"):
        compute_maps(box.points, box.normals, hand[None].float(), labels[:-1])
    with pytest.raises(ValueError, match=r"\[0, 16\)"):
        part_map(torch.zeros(1, 2, dtype=torch.long), torch.tensor([16, 0]))
    assert part_one_hot(torch.tensor([[0, 15]])).shape == (1, 2, NUM_PARTS)


def test_maps_from_hand_uses_the_hand_interface(box):
    hand_pts, labels, _, _ = three_part_hand(box)
    centres, mask = part_centroids(hand_pts[None].float(), labels)
    hand = SimpleNamespace(surface_parts=labels, part_mask=mask)
    state = SimpleNamespace(surface_points=hand_pts[None].float(), part_centres=centres)
    via_hand = maps_from_hand(hand, state, box.points, box.normals)
    direct = compute_maps(box.points, box.normals, hand_pts[None].float(), labels, centres, mask)
    assert torch.allclose(via_hand.contact, direct.contact) and torch.equal(via_hand.part, direct.part)


# ----------------------------------------------------------------------------- one currency
def _sampled(b=3, n=7):
    g = torch.Generator().manual_seed(0)
    contact = torch.rand(b, n, generator=g)
    part = torch.randint(0, NUM_PARTS, (b, n), generator=g)
    direction = torch.nn.functional.normalize(torch.randn(b, n, 3, generator=g), dim=-1)
    return {"contact": contact, "part": part, "direction": direction}


def test_object_maps_hold_the_maps_and_their_extras_apart():
    from cmt_core.maps import ObjectMaps

    raw = _sampled()
    probs = torch.rand(3, 7, NUM_PARTS)
    maps = ObjectMaps(**raw, extras={"part_probs": probs})
    assert maps.batch_size == 3 and maps.num_points == 7 and maps.has_parts
    assert maps.distance is None and maps.nearest is None and torch.equal(maps.part_probs, probs)
    assert sorted(maps.arrays()) == ["contact", "direction", "part"], "part_probs is not a map"
    for name in ("contact", "part", "direction"):
        assert torch.equal(maps[name], raw[name])
    contact_only = ObjectMaps(raw["contact"])
    assert not contact_only.has_parts and list(contact_only.arrays()) == ["contact"] and contact_only.part is None
    with pytest.raises(KeyError):
        maps["part_probs"]
    with pytest.raises(ValueError, match="unknown map 'pressure'"):
        ObjectMaps(raw["contact"], pressure=raw["contact"])


def test_object_maps_select_and_concatenate_rows():
    from cmt_core.maps import ObjectMaps

    maps = ObjectMaps(**_sampled(), extras={"part_probs": torch.rand(3, 7, NUM_PARTS)})
    rows = torch.tensor([2, 0, 2])
    picked = maps[rows]
    assert torch.equal(picked.direction, maps.direction[rows]) and torch.equal(picked.part, maps.part[rows])
    assert torch.equal(picked.part_probs, maps.part_probs[rows])
    joined = ObjectMaps.cat([maps[:1], maps[1:]])
    for name in ("contact", "part", "direction"):
        assert torch.equal(joined[name], maps[name])
    assert torch.equal(joined.part_probs, maps.part_probs)
    assert maps[0:1].batch_size == 1
    assert torch.equal(maps.repeat_each(2).part, maps.part.repeat_interleave(2, 0))
    flipped = maps.with_maps(direction=-maps.direction)
    assert torch.equal(flipped.direction, -maps.direction) and torch.equal(flipped.part, maps.part)


def test_object_maps_refuse_inconsistent_shapes():
    from cmt_core.maps import ObjectMaps

    raw = _sampled()
    with pytest.raises(ValueError, match="part map"):
        ObjectMaps(raw["contact"], raw["part"][:, :5], raw["direction"])
    with pytest.raises(ValueError, match="direction map"):
        ObjectMaps(raw["contact"], raw["part"], raw["direction"][..., :2])
    with pytest.raises(ValueError, match="points"):
        ObjectMaps(raw["contact"], points=torch.zeros(6, 3))


def test_object_maps_save_and_load_round_trip(tmp_path):
    import numpy as np

    from cmt_core.maps import ObjectMaps, load_maps
    from cmt_core.maps.io import read_maps_file

    raw = _sampled()
    points = torch.rand(7, 3)
    ObjectMaps(**raw, points=points, normals=points, info={"hand": "inspire"}).save(
        tmp_path / "m.npz", template_indices=np.arange(3))
    entries = read_maps_file(tmp_path / "m.npz")
    assert sorted(entries) == ["contact", "direction", "hand", "normals", "part", "points", "template_indices"]
    back = load_maps(tmp_path / "m.npz")
    assert isinstance(back, ObjectMaps) and back.part.dtype == torch.int64
    for name in ("contact", "part", "direction"):
        assert torch.equal(back[name], raw[name])
    assert torch.equal(back.points, points) and back.info["hand"] == "inspire"
    assert np.array_equal(back.info["template_indices"], np.arange(3))
    back.save(tmp_path / "again.npz")  # nothing is lost on the way through
    assert sorted(read_maps_file(tmp_path / "again.npz")) == sorted(entries)


def test_maps_files_of_the_older_writer_still_load(tmp_path):
    """A file as the earlier code wrote it (maps first, float64 points, unbatched rows) loads."""
    import numpy as np

    from cmt_core.maps import MapsFileError, load_maps

    raw = _sampled(b=1)
    np.savez_compressed(tmp_path / "old.npz", contact=raw["contact"][0].numpy(), part=raw["part"][0].numpy(),
                        direction=raw["direction"][0].numpy(), points=np.random.rand(7, 3), hand=np.asarray("mano"))
    back = load_maps(tmp_path / "old.npz")
    assert back.batch_size == 1 and torch.equal(back.part, raw["part"]) and back.info["hand"] == "mano"
    assert back.points.dtype == torch.float32 and back.normals is None
    np.savez_compressed(tmp_path / "bad.npz", contact=np.full((2, 7), np.nan, np.float32))
    with pytest.raises(MapsFileError, match="contact contains NaN"):
        load_maps(tmp_path / "bad.npz")
    np.savez_compressed(tmp_path / "bad.npz", contact=np.zeros((2, 7), np.float32), part=np.zeros((2, 6), np.int64))
    with pytest.raises(MapsFileError, match="part has shape"):
        load_maps(tmp_path / "bad.npz")
