"""Pictures of cmt's files: grasp files (docs/grasp_file.md) and maps files (``.npz``).

These are what ``cmt show`` and the ``--pictures`` options of other commands call. Each
returns the paths it wrote: one PNG per grasp / map row, plus one interactive HTML viewer.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ..errors import CmtError, GraspFileError
from .colours import OBJECT_GREY, contact_colours, direction_colours, fade, part_colours

PICTURE_POINTS = 2048  #: object points sampled for grasp pictures (N)
MAX_MAPS = 4  #: map rows drawn per maps file by default


class PictureError(CmtError):
    """A file cannot be pictured (unknown format, maps with nowhere to put them...)."""


def _numpy(x) -> np.ndarray:
    return x.detach().cpu().numpy() if hasattr(x, "detach") else np.asarray(x)


# ----------------------------------------------------------------------------- scenes
def map_scenes(points, contact, part=None, direction=None, *, prefix: str = "") -> list[dict]:
    """:func:`~cmt_core.viz.html.save_html` scenes of one map row: contact, part, direction."""
    points, contact = _numpy(points), _numpy(contact)
    scenes = [{"name": f"{prefix}contact", "points": points, "colors": contact_colours(contact)}]
    if part is not None:
        scenes.append({"name": f"{prefix}part", "points": points, "colors": fade(part_colours(_numpy(part)), contact)})
    if direction is not None:
        scenes.append({"name": f"{prefix}direction", "points": points,
                       "colors": fade(direction_colours(_numpy(direction)), contact)})
    return scenes


def grasp_scene(hand, pose, object_points, object_contact=None, *, name: str = "grasp") -> dict:
    """One HTML scene: hand surface points coloured by part, object grey or by contact."""
    from .pictures import posed_hand_points

    hand_pts, _, hand_parts = posed_hand_points(hand, pose)
    obj = _numpy(object_points)
    obj_rgb = np.tile(OBJECT_GREY, (len(obj), 1)) if object_contact is None else contact_colours(_numpy(object_contact))
    return {"name": name, "points": np.concatenate([obj, hand_pts]),
            "colors": np.concatenate([obj_rgb, part_colours(hand_parts)])}


# ----------------------------------------------------------------------------- grasp files
def render_grasp_file(
    grasp_file: str | os.PathLike,
    out_dir: str | os.PathLike,
    max_grasps: int = 4,
    html: bool = True,
    *,
    object: str | os.PathLike | None = None,
    n_points: int = PICTURE_POINTS,
    registry=None,
) -> list[Path]:
    """Pictures of the first ``max_grasps`` grasps of a grasp file on its object.

    Writes ``<stem>_grasp<i>.png`` (front / side / top; the object coloured by the grasp's
    contact map) and, with ``html``, ``<stem>.html`` (one scene per grasp) into
    ``out_dir``. ``object`` replaces the file's object mesh (its scale still applies);
    ``registry`` defaults to :func:`~cmt_core.plugins.build_registry`. Needs the file's hand
    installed. Returns the paths written.
    """
    import torch

    from ..grasp_file import load_grasp_file
    from ..maps import maps_from_hand
    from ..objects.cloud import ObjectCloud
    from ..plugins import build_registry
    from .html import save_html
    from .pictures import save_grasp_figure

    grasp_file = Path(grasp_file)
    gs = load_grasp_file(grasp_file)
    mesh = Path(object) if object is not None else gs.require_object_path()
    if not gs.grasps:
        raise GraspFileError(f"{grasp_file}: the grasp file holds no grasps")
    hand = (registry or build_registry()).load_hand(gs.hand)
    cloud = ObjectCloud.from_file(mesh, n_points, scale=gs.object_scale)
    count = max(1, min(int(max_grasps), len(gs.grasps)))
    poses = gs.poses(hand)[:count]
    with torch.no_grad():
        contact = maps_from_hand(hand, hand.forward(poses), cloud.points, cloud.normals).contact.cpu().numpy()
    points, normals = cloud.points.cpu().numpy(), cloud.normals.cpu().numpy()
    out_dir = Path(out_dir)
    written, scenes = [], []
    task = f" — {gs.task}" if gs.task else ""
    for i in range(count):
        metrics = gs.grasps[i].metrics
        extra = "".join(
            f", {k.replace('_', ' ')} {metrics[k]:.3g}" for k in ("penetration_mm", "coverage", "contact_error")
            if isinstance(metrics.get(k), (int, float))
        )
        title = f"{grasp_file.name} · grasp {i} · {hand.name} on {mesh.name}{task}{extra}"
        written.append(save_grasp_figure(out_dir / f"{grasp_file.stem}_grasp{i}.png", hand, poses[i], points,
                                         contact[i], object_normals=normals, title=title))
        scenes.append(grasp_scene(hand, poses[i], points, contact[i], name=f"grasp {i}"))
    if html:
        written.append(save_html(out_dir / f"{grasp_file.stem}.html", scenes,
                                 title=f"{grasp_file.name}: {hand.name} on {mesh.name}"))
    return written


# ----------------------------------------------------------------------------- maps files
def load_maps_points(maps, maps_file: Path, object=None, *, scale: float = 1.0, seed: int = 0):
    """(N, 3) points and (N, 3) normals (or None) the :class:`~cmt_core.maps.ObjectMaps`
    ``maps`` lie on, as numpy arrays.

    The file's own ``points`` win; otherwise ``object`` is sampled with N points and
    ``seed`` (as ``cmt recover`` does), falling back to the file's ``object`` entry when
    that file exists. Raises :class:`PictureError` when there is nowhere to put the maps.
    """
    from ..objects.cloud import ObjectCloud

    n = maps.num_points
    if maps.points is not None:
        normals = None if maps.normals is None else _numpy(maps.normals)
        return _numpy(maps.points).astype(np.float64), normals
    named = maps.info.get("object")
    if object is None and named is not None and Path(named).is_file():
        object = named
    if object is None:
        raise PictureError(
            f"{maps_file}: the maps file has no 'points'; pass the object they lie on (--object MESH)"
        )
    cloud = ObjectCloud.from_file(object, n, scale=scale, seed=seed)
    if cloud.num_points != n:
        raise PictureError(f"{object}: gave {cloud.num_points} points but the maps of {maps_file} have {n}")
    return cloud.points.cpu().numpy().astype(np.float64), cloud.normals.cpu().numpy()


def _rows(maps, limit: int) -> list[int]:
    return list(range(max(1, min(int(limit), maps.batch_size))))


def _row(maps, k: int, points, normals) -> dict:
    """Row ``k`` of an :class:`~cmt_core.maps.ObjectMaps` as numpy arrays (None where absent)."""
    return {
        "points": points,
        "normals": normals,
        **{name: None if maps[name] is None else _numpy(maps[name][k]) for name in ("contact", "part", "direction")},
    }


def render_maps_file(
    maps_npz: str | os.PathLike,
    out_dir: str | os.PathLike,
    object: str | os.PathLike | None = None,
    html: bool = True,
    *,
    scale: float = 1.0,
    max_maps: int = MAX_MAPS,
    seed: int = 0,
) -> list[Path]:
    """Pictures of the first ``max_maps`` map rows of a maps file.

    Writes ``<stem>_map<k>.png`` (contact / part / direction) and, with ``html``,
    ``<stem>_maps.html`` into ``out_dir``. ``object`` (mesh or point cloud, ``scale``,
    sampled with ``seed``) is needed only when the file has no ``points``. Returns the
    paths written.
    """
    from ..maps import load_maps
    from .html import save_html
    from .pictures import save_map_figure

    maps_npz = Path(maps_npz)
    maps = load_maps(maps_npz)
    points, normals = load_maps_points(maps, maps_npz, object, scale=scale, seed=seed)
    out_dir = Path(out_dir)
    written, scenes = [], []
    rows = _rows(maps, max_maps)
    hand = f" · {maps.info['hand']}" if "hand" in maps.info else ""
    for k in rows:
        row = _row(maps, k, points, normals)
        title = f"{maps_npz.name} · map {k} of {maps.batch_size}{hand} · {len(points)} points"
        written.append(save_map_figure(out_dir / f"{maps_npz.stem}_map{k}.png", row["points"], row["contact"],
                                       row["part"], row["direction"], normals=normals, title=title))
        scenes += map_scenes(points, row["contact"], row["part"], row["direction"],
                             prefix=f"map {k}: " if len(rows) > 1 else "")
    if html:
        written.append(save_html(out_dir / f"{maps_npz.stem}_maps.html", scenes, title=maps_npz.name))
    return written


def render_transfer_files(
    template_npz: str | os.PathLike,
    target_npz: str | os.PathLike,
    out_dir: str | os.PathLike,
    html: bool = True,
    *,
    template_object: str | os.PathLike | None = None,
    target_object: str | os.PathLike | None = None,
    scale: float = 1.0,
    max_maps: int = 1,
) -> list[Path]:
    """Side-by-side pictures of template maps and their transfer onto a target.

    Row k of each file is paired for k < ``max_maps`` (the target's rows cycle over the
    template's when it has more). Writes ``<template>_to_<target>_<k>.png`` and, with
    ``html``, ``<template>_to_<target>.html``. Returns the paths written.
    """
    from ..maps import load_maps
    from .html import save_html
    from .pictures import save_transfer_figure

    files = [Path(template_npz), Path(target_npz)]
    loaded = []
    for f, obj in zip(files, (template_object, target_object)):
        m = load_maps(f)
        loaded.append((m, *load_maps_points(m, f, obj, scale=scale)))
    (tm, tp, tn), (gm, gp, gn) = loaded
    stem = f"{files[0].stem}_to_{files[1].stem}"
    out_dir = Path(out_dir)
    written, scenes = [], []
    for k in _rows(gm, max_maps):
        template = dict(_row(tm, k % tm.batch_size, tp, tn), name=f"template: {files[0].name}")
        target = dict(_row(gm, k, gp, gn), name=f"target: {files[1].name}")
        written.append(save_transfer_figure(out_dir / f"{stem}_{k}.png", template, target,
                                            title=f"{files[0].name} → {files[1].name} · map {k}"))
        for label, d in (("template", template), ("target", target)):
            scenes += map_scenes(d["points"], d["contact"], d["part"], d["direction"], prefix=f"{k}: {label} ")
    if html:
        written.append(save_html(out_dir / f"{stem}.html", scenes, title=f"{files[0].name} → {files[1].name}"))
    return written


# ----------------------------------------------------------------------------- transfers
def transfer_pictures_dir(grasp_path: str | os.PathLike) -> Path:
    """Where the pictures of a transfer written to ``grasp_path`` go: ``<stem>_pictures/`` beside it."""
    path = Path(grasp_path)
    return path.with_name(path.stem + "_pictures")


def render_transfer_result(result, out_dir: str | os.PathLike, *, max_grasps: int = 3, html: bool = True) -> list[Path]:
    """Pictures of a :class:`~cmt_core.transfer.TransferResult` in ``out_dir``: the template
    and target maps side by side (``maps.png``, first sample), the ``max_grasps`` grasps of
    lowest recovery energy on the target (``grasp_<i>.png``) and an HTML viewer of them."""
    from .html import save_html
    from .pictures import save_grasp_figure, save_transfer_figure

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    tm, am = result.template_maps, result.maps
    k0 = int(result.template_indices[0])
    points = _numpy(result.target.points)
    written = [
        save_transfer_figure(
            out / "maps.png",
            {"points": tm["points"], "contact": tm["contact"][k0], "part": tm["part"][k0], "direction": tm["direction"][k0]},
            {"points": points, "contact": am["contact"][0], "part": am["part"][0], "direction": am["direction"][0]},
            title=f"{result.task!r}: template ({result.template_hand}) → target",
        )
    ]
    best = sorted(range(result.num), key=lambda i: result.metrics[i].get("energy", 0.0))[:max_grasps]
    for i in best:
        written.append(save_grasp_figure(out / f"grasp_{i}.png", result.hand, result.poses[i], points,
                                         object_contact=am["contact"][i]))
    if html:
        scenes = [grasp_scene(result.hand, result.poses[i], points, am["contact"][i], name=f"{result.hand.name} grasp {i}")
                  for i in best]
        written.append(save_html(out / "viewer.html", scenes))
    return [Path(p) for p in written]
