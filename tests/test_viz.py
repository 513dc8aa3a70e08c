"""Pictures (cmt_core.viz) and `cmt show`: valid, non-blank PNGs, an offline HTML viewer."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
import torch
import trimesh

from cmt_core.cli import main
from cmt_core.grasp_file import GraspSet, save_grasp_file
from cmt_core.maps import ObjectMaps, maps_from_hand
from cmt_core.objects.cloud import ObjectCloud
from cmt_core.parts import NUM_PARTS
from cmt_core.plugins import build_registry
from cmt_core.viz import (
    PART_COLOURS,
    Camera,
    render_maps_file,
    save_grasp_figure,
    save_html,
    save_map_figure,
    save_transfer_figure,
)

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
N = 256  # object points: tiny, the pictures only need to be drawn


def assert_picture(path) -> None:
    """A real PNG with something drawn on it (not a blank canvas)."""
    import matplotlib.image

    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC, f"{path} is not a PNG"
    assert len(data) > 10_000, f"{path} is suspiciously small ({len(data)} bytes)"
    img = matplotlib.image.imread(path)[..., :3]
    assert img.shape[0] > 200 and img.shape[1] > 200
    assert img.std() > 0.05, f"{path} looks blank"
    # coloured content, not only black text on white
    assert (img.max(-1) - img.min(-1) > 0.3).mean() > 0.005


def sphere_maps(n: int = N, seed: int = 0) -> dict:
    """Synthetic maps on a 4 cm sphere: contact near +x, parts and directions to match."""
    rng = np.random.default_rng(seed)
    pts = rng.normal(size=(n, 3))
    pts /= np.linalg.norm(pts, axis=1, keepdims=True)
    contact = np.clip(pts[:, 0], 0, 1) ** 2
    part = rng.integers(0, NUM_PARTS, n)
    centre = np.array([0.08, 0.0, 0.0])
    direction = centre - pts * 0.04
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    return {"points": pts * 0.04, "normals": pts, "contact": contact, "part": part, "direction": direction}


@pytest.fixture(scope="module")
def hand():
    return build_registry().load_hand("gripper3")


@pytest.fixture(scope="module")
def scene(tmp_path_factory, hand):
    """A sphere mesh, two gripper3 poses facing it, their grasp file and maps file."""
    root = tmp_path_factory.mktemp("scene")
    trimesh.creation.icosphere(subdivisions=2, radius=0.04).export(root / "ball.obj")
    cloud = ObjectCloud.from_file(root / "ball.obj", N)
    palm = hand.palm
    t = -(torch.tensor(palm.centre) + 0.045 * torch.tensor(palm.normal))
    poses = hand.make_pose(translation=torch.stack([t, t + torch.tensor([0.0, 0.0, 0.01])]))
    save_grasp_file(GraspSet.from_poses(hand, poses, object_mesh="ball.obj", task="hold the ball"), root / "ball.json")
    with torch.no_grad():
        maps = maps_from_hand(hand, hand.forward(poses), cloud.points, cloud.normals)
    bare = ObjectMaps(maps.contact, maps.part, maps.direction)
    bare.save(root / "ball_maps.npz", points=cloud.points, normals=cloud.normals, hand=hand.name)
    bare.save(root / "bare_maps.npz")  # no points: needs --object
    return {"root": root, "cloud": cloud, "poses": poses, "maps": maps}


# ----------------------------------------------------------------------------- library
def test_part_palette_is_sixteen_distinct_colours():
    assert PART_COLOURS.shape == (NUM_PARTS, 3)
    assert len({tuple(np.round(c, 3)) for c in PART_COLOURS}) == NUM_PARTS
    assert PART_COLOURS.min() >= 0 and PART_COLOURS.max() <= 1


@pytest.mark.parametrize("view", ["front", "side", "top", "iso"])
def test_camera_basis_is_orthonormal_and_looks_from_the_view(view):
    basis = Camera.view(view).basis()
    np.testing.assert_allclose(basis @ basis.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(basis) == pytest.approx(1.0)  # right-handed: right × up = towards camera
    if view == "top":
        np.testing.assert_allclose(basis[2], [0, 0, 1], atol=1e-12)


def test_map_figure(tmp_path):
    m = sphere_maps(1024)
    out = save_map_figure(tmp_path / "maps.png", m["points"], m["contact"], m["part"], m["direction"],
                          title="sphere", normals=m["normals"])
    assert out == tmp_path / "maps.png"
    assert_picture(out)


@pytest.mark.parametrize("words", [12, 40])
def test_long_title_stays_inside_the_picture(tmp_path, words):
    import matplotlib.image

    m = sphere_maps()
    title = " · ".join(f"long_object_name_{i}.json" for i in range(words))
    out = save_map_figure(tmp_path / "t.png", m["points"], m["contact"], title=title)
    img = matplotlib.image.imread(out)[..., :3]
    band = img[: int(0.25 * 110)]  # the title lines, above the panel titles
    dark = band.min(-1) < 0.5
    assert dark.any()  # a title is drawn
    cols = np.flatnonzero(dark.any(0))
    assert cols.min() >= 5 and cols.max() <= img.shape[1] - 6  # not cut at either edge


def test_map_figure_contact_only_accepts_tensors(tmp_path):
    m = sphere_maps()
    out = save_map_figure(tmp_path / "c.png", torch.as_tensor(m["points"]), torch.as_tensor(m["contact"]))
    assert_picture(out)


def test_map_figure_rejects_mismatched_shapes(tmp_path):
    m = sphere_maps()
    with pytest.raises(ValueError, match="contact"):
        save_map_figure(tmp_path / "x.png", m["points"], m["contact"][:-1])
    with pytest.raises(ValueError, match="part ids"):
        save_map_figure(tmp_path / "x.png", m["points"], m["contact"], m["part"] + NUM_PARTS)


def test_transfer_figure_with_different_point_counts(tmp_path):
    a, b = sphere_maps(N, seed=0), sphere_maps(2 * N, seed=1)
    b["points"] = b["points"] * np.array([1.0, 1.5, 2.0])  # an ellipsoid target
    del b["direction"]
    out = save_transfer_figure(tmp_path / "t.png", a, b, title="sphere → ellipsoid")
    assert_picture(out)


def test_grasp_figure(tmp_path, hand, scene):
    cloud = scene["cloud"]
    out = save_grasp_figure(tmp_path / "g.png", hand, scene["poses"][0], cloud.points,
                            scene["maps"].contact[0], object_normals=cloud.normals)
    assert_picture(out)
    grey = save_grasp_figure(tmp_path / "grey.png", hand, scene["poses"][0], cloud.points, views=("iso", (30, 45)))
    assert_picture(grey)


def test_grasp_figure_rejects_a_wrong_pose(tmp_path, hand, scene):
    with pytest.raises(ValueError, match="pose"):
        save_grasp_figure(tmp_path / "g.png", hand, torch.zeros(hand.pose_dim + 1), scene["cloud"].points)


def _payload_points(text: str) -> list[int]:
    """Points per scene in a viewer file (its colour strings are 6 hex digits a point)."""
    return [len(c) // 6 for c in re.findall(r'"c":"([0-9a-f]*)"', text)]


def test_html_is_self_contained(tmp_path):
    m = sphere_maps()
    big = np.random.default_rng(0).normal(size=(30_000, 3)) * 0.05
    scenes = [
        {"name": "first scene", "points": m["points"], "colors": np.tile([0.2, 0.4, 0.6], (N, 1))},
        {"name": "big </script> scene", "points": big, "colors": np.full((30_000, 3), 0.5)},
    ]
    out = save_html(tmp_path / "v.html", scenes, title="viewer")
    text = out.read_text()
    assert "http://" not in text and "https://" not in text
    assert not re.search(r"""(src|href)\s*=\s*["']?\s*(https?:)?//""", text, re.I)
    assert text.count("<script") == 1 and text.count("</script>") == 1  # the name cannot close it
    assert "first scene" in text and "big \\u003c/script\\u003e scene" in text
    assert "<canvas" in text and "wheel" in text and "pointermove" in text
    assert _payload_points(text) == [N, 20_000]  # subsampled above 20k
    assert out.stat().st_size < 1_000_000
    coords = re.search(r'"p":\[([^\]]*)\]', text).group(1).split(",")
    assert max(len(c.split(".")[-1]) for c in coords if "." in c and "e" not in c) <= 4


def test_html_rejects_bad_scenes(tmp_path):
    with pytest.raises(ValueError, match="at least one"):
        save_html(tmp_path / "v.html", [])
    with pytest.raises(ValueError, match="colors"):
        save_html(tmp_path / "v.html", [{"name": "a", "points": np.zeros((3, 3)), "colors": np.zeros((2, 3))}])


def test_render_maps_file(tmp_path, scene):
    written = render_maps_file(scene["root"] / "ball_maps.npz", tmp_path, max_maps=1)
    assert [p.name for p in written] == ["ball_maps_map0.png", "ball_maps_maps.html"]
    assert_picture(written[0])
    text = written[1].read_text()
    names = re.findall(r'"name":"([^"]*)"', text)
    assert names == ["contact", "part", "direction"]  # one map row: its three colourings
    assert _payload_points(text) == [N] * 3


# ----------------------------------------------------------------------------- cmt show
def _show(capsys, *args) -> tuple[int, list[str], str]:
    code = main(["show", *map(str, args)])
    out, err = capsys.readouterr()
    return code, out.split(), err


def test_show_grasp_file(tmp_path, capsys, scene):
    code, paths, _ = _show(capsys, scene["root"] / "ball.json", "--out", tmp_path, "--grasps", "1")
    assert code == 0
    assert paths == [str(tmp_path / "ball_grasp0.png"), str(tmp_path / "ball.html")]
    assert_picture(tmp_path / "ball_grasp0.png")
    text = (tmp_path / "ball.html").read_text()
    assert "grasp 0" in text and "grasp 1" not in text and "https://" not in text


def test_show_json_lists_the_written_files(tmp_path, capsys, scene):
    import json

    assert main(["show", str(scene["root"] / "ball_maps.npz"), "--out", str(tmp_path), "--grasps", "1", "--json"]) == 0
    paths = json.loads(capsys.readouterr().out)
    assert paths == [str(tmp_path / "ball_maps_map0.png"), str(tmp_path / "ball_maps_maps.html")]
    assert all(Path(p).is_file() for p in paths)


def test_show_maps_file_no_html(tmp_path, capsys, scene):
    code, paths, _ = _show(capsys, scene["root"] / "ball_maps.npz", "--out", tmp_path, "--no-html")
    assert code == 0
    assert paths == [str(tmp_path / f"ball_maps_map{k}.png") for k in range(2)]
    for p in paths:
        assert_picture(tmp_path / p)


def test_show_checks_maps_as_recover_does(tmp_path, capsys, scene):
    """`cmt show` reads maps files through the same typed reader as `cmt recover`: a part
    map of fractional ids is refused in one line naming the map, and nothing is drawn."""
    m = scene["maps"]
    bad = tmp_path / "fractional_parts.npz"
    np.savez(bad, points=scene["cloud"].points.numpy(), normals=scene["cloud"].normals.numpy(),
             contact=m.contact.numpy(), part=m.part.numpy() + 0.5, direction=m.direction.numpy())
    out = tmp_path / "pictures"
    code, paths, err = _show(capsys, bad, "--out", out)
    assert code == 1 and not paths
    assert "part map must hold whole numbers" in err and len(err.strip().splitlines()) == 1
    assert not out.exists() or not any(out.iterdir())


def test_show_maps_without_points_needs_an_object(tmp_path, capsys, scene):
    bare = scene["root"] / "bare_maps.npz"
    code, paths, err = _show(capsys, bare, "--out", tmp_path)
    assert code == 1 and not paths
    assert "points" in err and "--object" in err
    code, paths, _ = _show(capsys, bare, "--out", tmp_path, "--object", scene["root"] / "ball.obj",
                           "--grasps", "1", "--no-html")
    assert code == 0 and paths == [str(tmp_path / "bare_maps_map0.png")]


def test_show_two_maps_files_side_by_side(tmp_path, capsys, scene):
    code, paths, _ = _show(capsys, scene["root"] / "ball_maps.npz", scene["root"] / "bare_maps.npz",
                           "--object", scene["root"] / "ball.obj", "--object", scene["root"] / "ball.obj",
                           "--out", tmp_path)
    assert code == 0
    assert paths == [str(tmp_path / "ball_maps_to_bare_maps_0.png"), str(tmp_path / "ball_maps_to_bare_maps.html")]
    assert_picture(tmp_path / "ball_maps_to_bare_maps_0.png")


@pytest.mark.parametrize(
    "make_args, message",
    [
        pytest.param(lambda r: [r / "missing.npz"], "does not exist", id="missing"),
        pytest.param(lambda r: [r / "ball.obj"], "is a mesh", id="unknown-format"),
        pytest.param(lambda r: [r / "ball.json", r / "ball_maps.npz"], "both are maps files", id="json-pair"),
        pytest.param(lambda r: [r / "ball_maps.npz", "--object", r / "a.obj", "--object", r / "b.obj"],
                     "--object given 2 times", id="objects"),
    ],
)
def test_show_errors(tmp_path, capsys, scene, make_args, message):
    code, paths, err = _show(capsys, *make_args(scene["root"]), "--out", tmp_path)
    assert code == 1 and not paths
    assert err.startswith("cmt show: error:") and message in err


def test_show_refuses_a_count_below_one(tmp_path, capsys, scene):
    with pytest.raises(SystemExit) as exit_:
        main(["show", str(scene["root"] / "ball.json"), "--grasps", "0", "--out", str(tmp_path)])
    assert exit_.value.code == 2 and "at least 1" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_show_help_has_an_example(capsys):
    with pytest.raises(SystemExit):
        main(["show", "--help"])
    out = capsys.readouterr().out
    assert "example:" in out and "cmt show" in out.split("example:")[1]
