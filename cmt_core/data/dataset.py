"""The training-set builder behind ``cmt data build`` (and ``cmt data merge``).

For every (category, task, hand) **work item**:

1. **objects**: the category's fixed template instance (generator seed 0) and its target
   instances (seeds 1..T), each saved as a labelled mesh (``.ply`` + label ``.json``);
2. **clouds**: N surface points with outward normals and the semantic part of each point
   (``.npz``: ``points``, ``normals``, ``labels``, ``part_names``);
3. **template grasps**: analytical synthesis (:mod:`cmt_core.synthesis`) on the template
   with the task's parts, kept only when the simulator accepts them (grasp file, DESIGN §8);
4. **ground-truth target grasps**, one per template grasp and target: the template grasp
   *carried* to the target through the category's canonical frame (all instances share its
   axes, bounding-box centre at the origin), shifted by the offset between the two
   instances' allowed-part centroids, then **refined** on the target by the same energy
   (a few jittered restarts, shorter run) and accepted by the same filters and simulator.
   Where no restart of a carried grasp is accepted, a grasp **synthesised** afresh on the
   target for the task replaces it (recorded as ``source: "synthesised"``). A target that
   lacks the task's parts is skipped and recorded;
5. **maps**: contact, part and direction maps of every grasp on its object's cloud
   (:func:`cmt_core.maps.maps_from_hand`; ``.npz`` with (K, N) arrays);
6. **pairs**: every instance holding a version of template grasp k (the template itself and
   each target it was carried to) is a template for every other: all T·(T−1) ordered pairs
   of the T versions, one ``.npz`` each for the diffusion trainer
   (:func:`cmt_core.diffusion.data.write_map_pair`) with the task's paraphrases as
   ``task_text``. Target grasps synthesised afresh are no transfer of grasp k: they stay
   out of the pairs and are listed under ``excluded`` in the item record;
7. an **item record** (``items/<id>.json``) written last, listing outputs and yields.

Then ``manifest.json`` is rebuilt from every item record under the folder (sorted, no
timestamps), so a folder filled by several shards or resumed runs gets the same manifest as
one uninterrupted run; ``cmt data merge`` does only that step.

Layout under ``DIR``::

    dataset.json                          settings (a later build must match them)
    objects/<cat>/<cat>_<seed>.ply|.json  labelled meshes
    clouds/<cat>/<cat>_<seed>.npz
    tasks/<cat>.json                      task names, parts, approach, texts
    grasps/<cat>/<task>/<hand>/<object>.json
    maps/<cat>/<task>/<hand>/<object>.npz
    pairs/<cat>/<task>/<hand>/<target>_from_<template>_g<k>.npz   ← ``cmt train --data DIR/pairs``
    items/<cat>__<task>__<hand>.json
    manifest.json

Every file is written atomically (temporary file in the same folder, then ``os.replace``);
an item's outputs that exist and validate are kept on a rerun (resume after interruption).
Everything is deterministic given the settings: seeds derive from
``(seed, stage, category, task, hand, instance)`` by SHA-256.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable, Iterable, Sequence

import numpy as np
import torch

from ..grasp_file import GraspSet, atomic_write_text, file_mode, load_grasp_file, save_grasp_file
from ..synthesis import GraspSynthesis, SynthesisConfig, TaskRegion
from ..synthesis.errors import DatasetError, SynthesisError

FORMAT = "cmt-dataset/1"
#: How an item's pairs are formed: every ordered pair of the versions of a template grasp
#: (template instance + targets it was carried to); synthesised target grasps excluded.
PAIRING = "all-ordered-carried/1"
TASK_FREE = "any"  #: task slug of task-free grasps


# ----------------------------------------------------------------------------- profiles
@dataclass(frozen=True)
class DatasetProfile:
    """What a build covers and how hard it works on each grasp."""

    name: str
    categories: tuple[str, ...] | None  #: None: all 24 generated categories
    targets: int  #: target instances per category (generator seeds 1..targets)
    tasks: int | None  #: tasks per category (table order); None: all
    grasps: int  #: template grasps per (category, task, hand)
    num_points: int  #: N, points per cloud (paper: 2048)
    synthesis: SynthesisConfig  #: template synthesis (and fallback target synthesis)
    refine_steps: int  #: optimisation steps when carrying a grasp to a target
    refine_copies: int  #: restarts per carried grasp
    template_seed: int = 0  #: the fixed template instance of every category
    #: Synthesise a fresh target grasp where no restart of a carried one is accepted. Such
    #: a grasp is no transfer and never enters a pair, so profiles for training skip it.
    fresh_fallback: bool = True

    def describe(self) -> dict:
        d = asdict(self)
        d["synthesis"] = _config_dict(self.synthesis)
        return d


def _config_dict(cfg: SynthesisConfig) -> dict:
    d = asdict(cfg)
    d.pop("progress", None)
    return d


#: ``tiny``: seconds, for tests (2 categories × 2 instances × 1 task, N = 512; ~20 s for
#: one hand without a simulator). ``default``: the set the shipped model is trained on: 24
#: categories × 2 tasks = 48 work items per hand, 4 instances each (template + 3 targets), 3
#: template grasps per task, N = 2048. ``benchmarks/bench_synthesis.py`` builds real default
#: items and extrapolates: with MANO and the geometry simulator, one torch thread, on the
#: shared 2-core development machine, 53-65 s per item → 0.8 h, ~90 MB and ~260 pairs per
#: hand (1.4 h under heavier load); two hands fit the two-hour budget. The SAPIEN backend
#: costs ~1.2 s per simulated grasp (5 trials) on top and, at the time of writing, accepts
#: almost none of these grasps (0/24 MANO, 1/24 ShadowHand), so build with
#: ``--simulator geometry`` until that is resolved. ``transfer``: the set the shipped model
#: is trained on: 24 categories × 2 tasks, 12 targets, 3 template grasps found with more
#: restarts (48 × up to 4 rounds), every carried grasp refined from 6 restarts and no fresh
#: fallback synthesis (its grasps would not be paired); all ordered pairs of the versions of
#: each grasp make ~4,000 ShadowHand pairs in about an hour on two shards (README).
#: ``full``: clusters (shard it).
PROFILES: dict[str, DatasetProfile] = {
    "tiny": DatasetProfile(
        name="tiny", categories=("cylinder_bottle", "hammer"), targets=1, tasks=1, grasps=2, num_points=512,
        synthesis=SynthesisConfig(steps=80, restarts=8, max_rounds=1, trials=3, object_points=512, hand_points=128,
                                  self_points=96, region_points=1024, grid_resolution=32),
        refine_steps=40, refine_copies=2,
    ),
    "default": DatasetProfile(
        name="default", categories=None, targets=3, tasks=2, grasps=3, num_points=2048,
        synthesis=SynthesisConfig(steps=200, restarts=12, max_rounds=2, trials=5),
        refine_steps=80, refine_copies=2,
    ),
    "transfer": DatasetProfile(
        name="transfer", categories=None, targets=12, tasks=2, grasps=3, num_points=2048,
        synthesis=SynthesisConfig(steps=200, restarts=48, max_rounds=4, trials=5),
        refine_steps=100, refine_copies=6, fresh_fallback=False,
    ),
    "full": DatasetProfile(
        name="full", categories=None, targets=20, tasks=None, grasps=16, num_points=2048,
        synthesis=SynthesisConfig(steps=300, restarts=48, max_rounds=3),
        refine_steps=150, refine_copies=4,
    ),
}


def get_profile(name: str) -> DatasetProfile:
    try:
        return PROFILES[name]
    except KeyError:
        raise DatasetError(f"unknown dataset profile {name!r}; choose one of {', '.join(PROFILES)}") from None


def parse_shard(text: str | None) -> tuple[int, int] | None:
    """``"K/N"`` (K in 0..N−1) → (K, N); None → None."""
    if text is None:
        return None
    try:
        k, n = (int(x) for x in str(text).split("/"))
    except ValueError:
        raise DatasetError(f"--shard must look like K/N (e.g. 0/4), got {text!r}") from None
    if n < 1 or not 0 <= k < n:
        raise DatasetError(f"--shard {text}: need N ≥ 1 and 0 ≤ K < N (shards are numbered from 0)")
    return k, n


# ----------------------------------------------------------------------------- small helpers
def stable_seed(*parts) -> int:
    """A 31-bit seed from any printable parts (SHA-256; stable across runs and machines)."""
    h = hashlib.sha256("\x1f".join(str(p) for p in parts).encode()).digest()
    return int.from_bytes(h[:4], "little") & 0x7FFFFFFF


def _atomic_npz(path: Path, **arrays) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.fchmod(fd, file_mode())
        with os.fdopen(fd, "wb") as fh:
            np.savez(fh, **arrays)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _npz_ok(path: Path, shapes: dict[str, tuple | None]) -> bool:
    """The file loads and holds ``shapes`` (None: any shape; −1 entries: any size)."""
    if not path.is_file():
        return False
    try:
        with np.load(path, allow_pickle=False) as z:
            for key, shape in shapes.items():
                if key not in z:
                    return False
                if shape is not None:
                    arr = z[key]
                    if arr.ndim != len(shape) or any(s not in (-1, a) for s, a in zip(shape, arr.shape)):
                        return False
                    if arr.dtype.kind == "f" and not np.isfinite(arr).all():
                        return False
        return True
    except Exception:
        return False


def _json_ok(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text())
    except Exception:
        return None


def _rel(path: Path, start: Path) -> str:
    return os.path.relpath(path, start).replace(os.sep, "/")


# ----------------------------------------------------------------------------- instances
@dataclass
class Instance:
    """One object of the build: generated (category, seed) or a user mesh."""

    category: str
    name: str  #: file stem, unique within the category
    seed: int | None  #: generator seed (None for user meshes)
    labelled_fn: Callable  #: () → LabelledMesh
    tasks_fn: Callable | None = None  #: () → tasks (user meshes); None: the category's tasks
    _cache: dict = field(default_factory=dict)

    def labelled(self):
        if "lm" not in self._cache:
            self._cache["lm"] = self.labelled_fn()
        return self._cache["lm"]


@dataclass(frozen=True)
class WorkItem:
    category: str
    task: object | None  #: a Task, or None (task-free)
    hand: str

    @property
    def task_slug(self) -> str:
        return TASK_FREE if self.task is None else self.task.name

    @property
    def id(self) -> str:
        return f"{self.category}/{self.task_slug}/{self.hand}"

    @property
    def file_stem(self) -> str:
        return f"{self.category}__{self.task_slug}__{self.hand}"


# ----------------------------------------------------------------------------- the builder
class DatasetBuilder:
    """Builds (or resumes) a dataset folder. See the module docstring for what it writes.

    ``hands``: registered hand names; ``registry``: a plugin registry (default: a fresh one);
    ``simulator``: a simulator name, ``None`` for the registry's default, or ``"none"`` to keep
    grasps on the geometric filters alone; ``user_meshes``: a folder of user meshes to use
    instead of the generated categories (:mod:`cmt_core.data.user_meshes`).
    ``on_output(kind, path)`` is called after every file written (progress hooks, tests).
    """

    def __init__(
        self,
        out: str | Path,
        profile: DatasetProfile | str = "tiny",
        hands: Sequence[str] = (),
        *,
        seed: int = 0,
        registry=None,
        simulator: str | None = None,
        user_meshes: str | Path | None = None,
        user_scale: float = 1.0,
        categories: Sequence[str] | None = None,
        progress: bool = True,
        on_output: Callable[[str, Path], None] | None = None,
    ):
        from ..plugins import build_registry

        self.out = Path(out)
        self.profile = get_profile(profile) if isinstance(profile, str) else profile
        self.registry = registry if registry is not None else build_registry()
        self.hand_names = list(hands) or self.registry.hand_names()
        if not self.hand_names:
            raise DatasetError("no hands given and none registered; pass --hands (see `cmt hands`)")
        for h in self.hand_names:
            self.registry.hand_spec(h)  # UnknownHandError names the registered ones
        self.seed = int(seed)
        self.simulator_name = simulator
        self.user_meshes = None if user_meshes is None else Path(user_meshes)
        self.user_scale = float(user_scale)
        self.progress = progress
        self.on_output = on_output
        self._hands: dict = {}
        self._sim = None
        self._clouds: dict = {}
        self.categories = self._resolve_categories(categories)
        self.instances = self._instances()

    # ------------------------------------------------------------------ setup
    def _resolve_categories(self, categories) -> list[str]:
        if self.user_meshes is not None:
            return []
        from .categories import category_names, get_category

        names = list(categories) if categories else (list(self.profile.categories) if self.profile.categories else category_names())
        return [get_category(n).name for n in names]  # UnknownCategoryError lists the known ones

    def _instances(self) -> dict[str, list[Instance]]:
        """Category → [template, targets...]."""
        out: dict[str, list[Instance]] = {}
        if self.user_meshes is not None:
            from .user_meshes import group_by_category, scan_user_meshes

            for cat, objs in group_by_category(scan_user_meshes(self.user_meshes, scale=self.user_scale)).items():
                out[cat] = [Instance(cat, o.name, None, o.labelled_mesh, (lambda o=o: o.tasks)) for o in objs]
            self.categories = list(out)
            return out
        from .categories import generate

        p = self.profile
        for cat in self.categories:
            seeds = [p.template_seed] + [s for s in range(p.template_seed + 1, p.template_seed + 1 + p.targets)]
            out[cat] = [Instance(cat, f"{cat}_{s:04d}", s, (lambda c=cat, s=s: generate(c, s))) for s in seeds]
        return out

    def settings(self) -> dict:
        return {
            "format": FORMAT,
            "profile": self.profile.describe(),
            "hands": list(self.hand_names),
            "seed": self.seed,
            "simulator": self.simulator_name or "default",
            "categories": list(self.categories),
            "user_meshes": None if self.user_meshes is None else str(self.user_meshes),
            "user_scale": self.user_scale,
        }

    def _check_settings(self) -> None:
        path = self.out / "dataset.json"
        mine = json.loads(json.dumps(self.settings()))  # as it reads back (tuples → lists)
        if path.is_file():
            theirs = _json_ok(path)
            if theirs != mine:
                raise DatasetError(
                    f"{self.out} was built with other settings ({path}); use a new folder, the same "
                    "--profile/--hands/--seed/--simulator, or delete the folder to rebuild"
                )
        else:
            atomic_write_text(path, json.dumps(mine, indent=1, sort_keys=True) + "\n")

    def tasks_of(self, category: str) -> list:
        """Tasks of ``category`` the build covers (``[None]``: task-free)."""
        insts = self.instances[category]
        if insts[0].tasks_fn is not None:
            tasks = list(insts[0].tasks_fn())
        else:
            from .tasks import tasks_for

            tasks = tasks_for(category)
        if self.profile.tasks is not None:
            tasks = tasks[: self.profile.tasks]
        return tasks or [None]

    def plan(self) -> list[WorkItem]:
        """Every work item, in a fixed order (category, task, hand)."""
        items = []
        for cat in self.categories:
            for task in self.tasks_of(cat):
                for hand in self.hand_names:
                    items.append(WorkItem(cat, task, hand))
        return items

    # ------------------------------------------------------------------ resources
    def hand(self, name: str):
        if name not in self._hands:
            self._hands[name] = self.registry.load_hand(name)
        return self._hands[name]

    def simulator(self):
        if self.simulator_name == "none":
            return None
        if self._sim is None:
            if not self.registry.simulator_names():
                raise DatasetError(
                    "no simulator is registered, so grasps cannot be validated; install one (pip install "
                    "'cmt[sim]', see `cmt simulators`) or pass --simulator none"
                )
            self._sim = self.registry.load_simulator(self.simulator_name)
        return self._sim

    def _emit(self, kind: str, path: Path) -> None:
        if self.on_output is not None:
            self.on_output(kind, path)

    # ------------------------------------------------------------------ objects and clouds
    def object_path(self, inst: Instance) -> Path:
        return self.out / "objects" / inst.category / f"{inst.name}.ply"

    def cloud_path(self, inst: Instance) -> Path:
        return self.out / "clouds" / inst.category / f"{inst.name}.npz"

    def ensure_object(self, inst: Instance) -> Path:
        from .categories.labelled import load_labelled

        path = self.object_path(inst)
        if path.is_file():
            try:
                lm = load_labelled(path)
                inst._cache["lm"] = lm
                return path
            except Exception:
                pass
        inst.labelled().save(path)
        # use the mesh as the file holds it (float32 vertices), so a resumed build, which
        # reads the file, samples the same clouds and synthesises the same grasps
        inst._cache["lm"] = load_labelled(path)
        self._emit("object", path)
        return path

    def ensure_cloud(self, inst: Instance):
        """(ObjectCloud, labels (N,), part_names) of an instance, written once."""
        from ..objects.cloud import ObjectCloud

        key = (inst.category, inst.name)
        if key in self._clouds:
            return self._clouds[key]
        self.ensure_object(inst)
        lm = inst.labelled()
        n = self.profile.num_points
        obj = ObjectCloud.from_mesh(lm.mesh, n, seed=0, source=str(self.object_path(inst)))
        path = self.cloud_path(inst)
        labels = None
        if _npz_ok(path, {"points": (n, 3), "normals": (n, 3), "labels": (n,), "part_names": None}):
            with np.load(path, allow_pickle=False) as z:
                if np.allclose(z["points"], obj.points.numpy(), atol=1e-6):
                    labels = z["labels"].astype(np.int64)
        if labels is None:
            labels = _label_points(lm, obj.points.numpy())
            _atomic_npz(path, points=obj.points.numpy().astype(np.float32), normals=obj.normals.numpy().astype(np.float32),
                        labels=labels, part_names=np.asarray(lm.part_names, dtype=np.str_),
                        category=np.asarray(inst.category), instance=np.asarray(inst.name))
            self._emit("cloud", path)
        self._clouds[key] = (obj, labels, tuple(lm.part_names))
        return self._clouds[key]

    def write_tasks(self, category: str) -> Path:
        path = self.out / "tasks" / f"{category}.json"
        tasks = [
            {"name": TASK_FREE, "parts": None, "approach": None, "texts": [_task_free_text(category)]} if t is None else
            {"name": t.name, "parts": list(t.parts), "approach": t.approach, "texts": list(t.texts)}
            for t in self.tasks_of(category)
        ]
        text = json.dumps({"category": category, "tasks": tasks}, indent=1) + "\n"
        if not path.is_file() or path.read_text() != text:
            atomic_write_text(path, text)
            self._emit("tasks", path)
        return path

    # ------------------------------------------------------------------ grasps
    def _synth(self, item: WorkItem, inst: Instance, cfg: SynthesisConfig) -> GraspSynthesis:
        hand = self.hand(item.hand)
        obj, _, _ = self.ensure_cloud(inst)
        lm = inst.labelled()
        parts = None if item.task is None else list(item.task.parts)
        approach = None if item.task is None else item.task.approach
        region = TaskRegion.from_labelled_mesh(lm, parts, approach=approach, n=cfg.region_points, seed=0)
        return GraspSynthesis(hand, obj, region, cfg, simulator=self.simulator())

    def grasp_path(self, item: WorkItem, inst: Instance) -> Path:
        return self.out / "grasps" / item.category / item.task_slug / item.hand / f"{inst.name}.json"

    def maps_path(self, item: WorkItem, inst: Instance) -> Path:
        return self.out / "maps" / item.category / item.task_slug / item.hand / f"{inst.name}.npz"

    def pair_path(self, item: WorkItem, template: Instance, target: Instance, k: int) -> Path:
        """``pairs/<cat>/<task>/<hand>/<target>_from_<template>_g<k>.npz``."""
        return (self.out / "pairs" / item.category / item.task_slug / item.hand
                / f"{target.name}_from_{template.name}_g{k}.npz")

    def _load_grasps(self, path: Path, hand) -> GraspSet | None:
        if not path.is_file():
            return None
        try:
            gs = load_grasp_file(path)
            gs.poses(hand)  # joints by name, within limits
            if "synthesis" not in gs.extra:
                return None
            return gs
        except Exception:
            return None

    def _save_grasps(self, path: Path, hand, poses, metrics, inst: Instance, item: WorkItem, summary: dict, extra: dict | None = None) -> GraspSet:
        gs = GraspSet.from_poses(
            hand, poses if len(poses) else torch.zeros(0, hand.pose_dim), object_mesh=_rel(self.object_path(inst), path.parent),
            task=None if item.task is None else item.task.text, metrics=metrics if len(poses) else None,
        )
        gs.extra["synthesis"] = summary
        gs.extra["object_id"] = f"{inst.category}/{inst.name}"
        gs.extra["task_name"] = item.task_slug
        if extra:
            gs.extra.update(extra)
        save_grasp_file(gs, path)
        self._emit("grasps", path)
        return gs

    def template_grasps(self, item: WorkItem, inst: Instance) -> GraspSet:
        hand = self.hand(item.hand)
        path = self.grasp_path(item, inst)
        gs = self._load_grasps(path, hand)
        if gs is not None:
            return gs
        synth = self._synth(item, inst, self.profile.synthesis)
        res = synth.run(self.profile.grasps, seed=stable_seed(self.seed, "template", item.id, inst.name))
        return self._save_grasps(path, hand, res.poses, res.metrics, inst, item, res.summary(), {"role": "template"})

    def target_grasps(self, item: WorkItem, template: Instance, inst: Instance, tgs: GraspSet) -> GraspSet:
        """Ground truth on a target: carried template grasps, refined; fresh where none passed."""
        hand = self.hand(item.hand)
        path = self.grasp_path(item, inst)
        gs = self._load_grasps(path, hand)
        if gs is not None:
            return gs
        p = self.profile
        k = len(tgs.grasps)
        if k == 0:
            return self._save_grasps(path, hand, [], [], inst, item, {"attempted": 0, "accepted": 0, "yield": 0.0},
                                     {"role": "target", "template": template.name})
        synth = self._synth(item, inst, p.synthesis)
        template_poses = tgs.poses(hand)
        shift = _region_shift(self._synth_region_centroid(item, template), self._synth_region_centroid(item, inst))
        carried = template_poses.clone()
        carried[:, 0:3] = carried[:, 0:3] + torch.as_tensor(shift, dtype=carried.dtype)
        seed = stable_seed(self.seed, "target", item.id, inst.name)
        best, metrics, res = synth.refine(carried, copies=p.refine_copies, steps=p.refine_steps, seed=seed)
        attempted, accepted = res.attempted, res.accepted
        rejected = {f"refine_{r}": n for r, n in res.rejected.items()}
        missing = [j for j in range(k) if best[j] is None]
        if missing and p.fresh_fallback:
            fresh = synth.run(len(missing), seed=seed + 1)
            attempted += fresh.attempted
            accepted += fresh.accepted
            rejected.update({f"fresh_{r}": n for r, n in fresh.rejected.items()})
            for j, pose, m in zip(missing, fresh.poses, fresh.metrics):
                best[j], metrics[j] = pose, m
        rows = [j for j in range(k) if best[j] is not None]
        poses = torch.stack([best[j] for j in rows]) if rows else []
        mets = [dict(metrics[j], template_grasp=j) for j in rows]
        summary = {"attempted": attempted, "accepted": accepted, "yield": round(accepted / attempted, 4) if attempted else 0.0,
                   "carried": sum(1 for m in mets if m.get("source") == "carried"),
                   "synthesised": sum(1 for m in mets if m.get("source") == "synthesised"),
                   "rejected": dict(sorted(rejected.items())), "simulator": res.simulator}
        return self._save_grasps(path, hand, poses, mets, inst, item, summary, {"role": "target", "template": template.name})

    def _synth_region_centroid(self, item: WorkItem, inst: Instance) -> np.ndarray:
        lm = inst.labelled()
        parts = None if item.task is None else list(item.task.parts)
        pts, labels = lm.sample_points(2048, seed=0)
        if parts is not None:
            ids = [lm.part_names.index(p) for p in parts if p in lm.part_names]
            pts = pts[np.isin(labels, ids)]
        return pts.mean(0) if len(pts) else np.zeros(3)

    # ------------------------------------------------------------------ maps and pairs
    def ensure_maps(self, item: WorkItem, inst: Instance, gs: GraspSet) -> dict[str, np.ndarray]:
        from ..maps import maps_from_hand

        hand = self.hand(item.hand)
        n = self.profile.num_points
        k = len(gs.grasps)
        path = self.maps_path(item, inst)
        shapes = {"contact": (k, n), "part": (k, n), "direction": (k, n, 3)}
        if _npz_ok(path, shapes):
            with np.load(path, allow_pickle=False) as z:
                return {key: z[key] for key in shapes}
        obj, _, _ = self.ensure_cloud(inst)
        if k:
            with torch.no_grad():
                state = hand.forward(gs.poses(hand))
                maps = maps_from_hand(hand, state, obj.points, obj.normals)
            out = {"contact": maps.contact.cpu().numpy().astype(np.float32),
                   "part": maps.part.cpu().numpy().astype(np.int64),
                   "direction": maps.direction.cpu().numpy().astype(np.float32)}
        else:
            out = {"contact": np.zeros((0, n), np.float32), "part": np.zeros((0, n), np.int64),
                   "direction": np.zeros((0, n, 3), np.float32)}
        _atomic_npz(path, **out)
        self._emit("maps", path)
        return out

    def ensure_pair(self, item: WorkItem, template: Instance, tmaps, t_row: int, target: Instance, amaps, a_row: int,
                    k_template: int) -> Path:
        """One pair file: row ``t_row`` of ``template``'s maps → row ``a_row`` of ``target``'s,
        both versions of template grasp ``k_template``. Kept when it exists and validates."""
        from ..diffusion.data import ARRAY_KEYS, make_map_pair, write_map_pair

        path = self.pair_path(item, template, target, k_template)
        n = self.profile.num_points
        shapes = {key: ((n, 3) if key.endswith(("points", "direction")) else (n,)) for key in ARRAY_KEYS}
        shapes["task_text"] = None
        if _npz_ok(path, shapes):
            return path
        tcloud, _, _ = self.ensure_cloud(template)
        acloud, _, _ = self.ensure_cloud(target)
        texts = [_task_free_text(item.category)] if item.task is None else list(item.task.texts)
        sample = make_map_pair(
            tcloud.points.numpy(), tmaps["contact"][t_row], tmaps["part"][t_row], tmaps["direction"][t_row],
            acloud.points.numpy(), amaps["contact"][a_row], amaps["part"][a_row], amaps["direction"][a_row],
            texts[0], target_object=f"{target.category}/{target.name}",
        )
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        os.fchmod(fd, file_mode())
        os.close(fd)
        try:
            write_map_pair(tmp, sample, texts, template_object=f"{template.category}/{template.name}")
            os.replace(tmp, path)
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise
        self._emit("pair", path)
        return path

    def ensure_pairs(self, item: WorkItem, versions: dict[int, list[tuple[Instance, dict, int]]]) -> list[dict]:
        """Every ordered pair of versions of each template grasp (paper Sec. 4's pairs,
        generalised: any instance holding a version of grasp k is a template for the others).

        ``versions``: template grasp k → [(instance, its maps, row of grasp k in them)], the
        template instance first. Only the template's own grasp and *carried* target grasps
        count as versions; a target grasp synthesised afresh is no transfer of grasp k.
        T versions give T·(T−1) pairs. Returns the pair records (file, objects, grasp, source).
        """
        records = []
        for k in sorted(versions):
            for a, (t_inst, t_maps, t_row) in enumerate(versions[k]):
                for b, (a_inst, a_maps, a_row) in enumerate(versions[k]):
                    if a == b:
                        continue
                    path = self.ensure_pair(item, t_inst, t_maps, t_row, a_inst, a_maps, a_row, k)
                    records.append({"file": _rel(path, self.out), "template": t_inst.name, "target": a_inst.name,
                                    "template_grasp": k, "source": "carried"})
        return records

    # ------------------------------------------------------------------ one work item
    def item_path(self, item: WorkItem) -> Path:
        return self.out / "items" / f"{item.file_stem}.json"

    def run_item(self, item: WorkItem) -> dict:
        insts = self.instances[item.category]
        template, targets = insts[0], insts[1:]
        for inst in insts:
            self.ensure_cloud(inst)
        self.write_tasks(item.category)
        record = {"id": item.id, "category": item.category, "task": item.task_slug, "hand": item.hand,
                  "task_parts": None if item.task is None else list(item.task.parts), "targets": [], "pairs": [],
                  "excluded": [], "pairing": PAIRING}
        t_parts = set(template.labelled().present_parts())
        if item.task is not None and not item.task.applies_to(t_parts):
            record["skipped"] = f"template {template.name} lacks the task's parts {list(item.task.parts)}"
        else:
            try:
                tgs = self.template_grasps(item, template)
            except SynthesisError as exc:
                tgs = None
                record["skipped"] = f"template synthesis impossible: {exc}"
            if tgs is not None:
                tmaps = self.ensure_maps(item, template, tgs)
                record["template"] = {"object": template.name, "grasps": _rel(self.grasp_path(item, template), self.out),
                                      "maps": _rel(self.maps_path(item, template), self.out),
                                      "kept": len(tgs.grasps), "synthesis": tgs.extra["synthesis"]}
                versions = {k: [(template, tmaps, k)] for k in range(len(tgs.grasps))}
                for inst in targets:
                    entry = {"object": inst.name}
                    if item.task is not None and not item.task.applies_to(set(inst.labelled().present_parts())):
                        entry["skipped"] = f"lacks the task's parts {list(item.task.parts)}"
                        record["targets"].append(entry)
                        continue
                    try:
                        ags = self.target_grasps(item, template, inst, tgs)
                    except SynthesisError as exc:
                        entry["skipped"] = f"synthesis impossible: {exc}"
                        record["targets"].append(entry)
                        continue
                    amaps = self.ensure_maps(item, inst, ags)
                    entry.update(grasps=_rel(self.grasp_path(item, inst), self.out), maps=_rel(self.maps_path(item, inst), self.out),
                                 kept=len(ags.grasps), synthesis=ags.extra["synthesis"])
                    record["targets"].append(entry)
                    for row, g in enumerate(ags.grasps):
                        k = int(g.metrics.get("template_grasp", row))
                        source = g.metrics.get("source", "synthesised")
                        if source == "carried" and k < len(tgs.grasps):
                            versions[k].append((inst, amaps, row))
                        else:
                            record["excluded"].append({"target": inst.name, "template_grasp": k, "source": source})
                record["pairs"] = self.ensure_pairs(item, versions)
        atomic_write_text(self.item_path(item), json.dumps(record, indent=1, sort_keys=True) + "\n")
        self._emit("item", self.item_path(item))
        return record

    def _item_done(self, item: WorkItem) -> bool:
        rec = _json_ok(self.item_path(item))
        if rec is None or rec.get("id") != item.id or rec.get("pairing") != PAIRING:
            return False  # a record of older pairing is redone (its grasps and maps are kept)
        files = [p["file"] for p in rec.get("pairs", [])]
        if "template" in rec:
            files += [rec["template"]["grasps"], rec["template"]["maps"]]
        for t in rec.get("targets", []):
            files += [t[k] for k in ("grasps", "maps") if k in t]
        return all((self.out / f).is_file() for f in files)

    # ------------------------------------------------------------------ the build
    def build(self, shard: tuple[int, int] | None = None, limit: int | None = None) -> dict:
        """Process the plan (every N-th item for ``shard=(K, N)``; at most ``limit`` items
        that needed work), then rebuild and return the manifest."""
        self.out.mkdir(parents=True, exist_ok=True)
        self._check_settings()
        plan = self.plan()
        mine = [it for i, it in enumerate(plan) if shard is None or i % shard[1] == shard[0]]
        bar = None
        if self.progress:
            from tqdm.auto import tqdm

            bar = tqdm(total=len(mine), desc="cmt data build", unit="item")
        done = 0
        for item in mine:
            if bar is not None:
                bar.set_postfix_str(item.id)
            if not self._item_done(item):
                if limit is not None and done >= limit:
                    break
                self.run_item(item)
                done += 1
            if bar is not None:
                bar.update(1)
        if bar is not None:
            bar.close()
        return write_manifest(self.out, [it.id for it in plan])


# ----------------------------------------------------------------------------- manifest
def build_manifest(out: str | Path, expected: Iterable[str] | None = None) -> dict:
    """The manifest of a folder, from its item records alone (deterministic)."""
    out = Path(out)
    settings = _json_ok(out / "dataset.json")
    if settings is None:
        raise DatasetError(f"{out} is not a dataset folder (no readable dataset.json); build it with `cmt data build`")
    records = []
    for p in sorted((out / "items").glob("*.json")):
        rec = _json_ok(p)
        if rec is None:
            raise DatasetError(f"{p} is not valid JSON; delete it and rerun `cmt data build` to redo that item")
        records.append(rec)
    records.sort(key=lambda r: r["id"])
    ids = [r["id"] for r in records]
    expected = sorted(expected) if expected is not None else None
    per_cat: dict[str, int] = {}
    per_task: dict[str, int] = {}
    per_hand: dict[str, int] = {}
    sources: dict[str, int] = {}
    excluded = 0
    syn = {"template": [0, 0], "target": [0, 0]}
    objects = set()
    for r in records:
        n = len(r.get("pairs", []))
        per_cat[r["category"]] = per_cat.get(r["category"], 0) + n
        key = f"{r['category']}/{r['task']}"
        per_task[key] = per_task.get(key, 0) + n
        per_hand[r["hand"]] = per_hand.get(r["hand"], 0) + n
        for pr in r.get("pairs", []):
            sources[pr["source"]] = sources.get(pr["source"], 0) + 1
        excluded += len(r.get("excluded", []))
        if "template" in r:
            objects.add(f"{r['category']}/{r['template']['object']}")
            s = r["template"]["synthesis"]
            syn["template"][0] += s.get("attempted", 0)
            syn["template"][1] += s.get("accepted", 0)
        for t in r.get("targets", []):
            objects.add(f"{r['category']}/{t['object']}")
            if "synthesis" in t:
                syn["target"][0] += t["synthesis"].get("attempted", 0)
                syn["target"][1] += t["synthesis"].get("accepted", 0)
    manifest = {
        "format": FORMAT,
        "settings": settings,
        "pairs_dir": "pairs",
        "complete": None if expected is None else set(expected) <= set(ids),
        "missing": None if expected is None else [i for i in expected if i not in set(ids)],
        "counts": {
            "items": len(records),
            "objects": len(objects),
            "pairs": sum(per_cat.values()),
            "template_grasps": sum(r.get("template", {}).get("kept", 0) for r in records),
            "target_grasps": sum(t.get("kept", 0) for r in records for t in r.get("targets", [])),
            "pairs_by_source": dict(sorted(sources.items())),
            "target_grasps_not_paired": excluded,
            "pairs_per_category": dict(sorted(per_cat.items())),
            "pairs_per_task": dict(sorted(per_task.items())),
            "pairs_per_hand": dict(sorted(per_hand.items())),
            "skipped": sorted([r["id"] for r in records if "skipped" in r]),
        },
        "synthesis_yield": {
            k: {"attempted": a, "accepted": b, "yield": round(b / a, 4) if a else None} for k, (a, b) in syn.items()
        },
        "items": records,
    }
    return manifest


def write_manifest(out: str | Path, expected: Iterable[str] | None = None) -> dict:
    """Rebuild ``manifest.json`` from the item records (``expected``: the planned item ids)."""
    out = Path(out)
    manifest = build_manifest(out, expected)
    atomic_write_text(out / "manifest.json", json.dumps(manifest, indent=1, sort_keys=True) + "\n")
    return manifest


def merge(out: str | Path, registry=None) -> dict:
    """Rebuild ``manifest.json`` from the item records of every shard (``cmt data merge``).

    The expected items are re-planned from ``dataset.json``, so a missing shard shows in
    ``missing``."""
    out = Path(out)
    settings = _json_ok(out / "dataset.json")
    if settings is None:
        raise DatasetError(f"{out} is not a dataset folder (no readable dataset.json)")
    prof = settings["profile"]
    profile = DatasetProfile(
        name=prof["name"], categories=tuple(prof["categories"]) if prof["categories"] else None, targets=prof["targets"],
        tasks=prof["tasks"], grasps=prof["grasps"], num_points=prof["num_points"],
        synthesis=_synthesis_from_dict(prof["synthesis"]), refine_steps=prof["refine_steps"],
        refine_copies=prof["refine_copies"], template_seed=prof["template_seed"],
        fresh_fallback=prof.get("fresh_fallback", True),
    )
    builder = DatasetBuilder(out, profile, settings["hands"], seed=settings["seed"], registry=registry,
                             simulator=None if settings["simulator"] == "default" else settings["simulator"],
                             user_meshes=settings["user_meshes"], user_scale=settings.get("user_scale", 1.0),
                             categories=settings["categories"] or None, progress=False)
    return write_manifest(out, [it.id for it in builder.plan()])


def _synthesis_from_dict(d: dict) -> SynthesisConfig:
    from ..synthesis.config import AcceptanceConfig, AnnealingConfig, SynthesisWeights

    d = dict(d)
    d["weights"] = SynthesisWeights(**d["weights"])
    d["annealing"] = AnnealingConfig(**d["annealing"])
    d["acceptance"] = AcceptanceConfig(**d["acceptance"])
    return SynthesisConfig(**d)


def summary_lines(manifest: dict) -> list[str]:
    """Human-readable summary of a manifest (what ``cmt data build`` prints)."""
    c = manifest["counts"]
    lines = [
        f"items {c['items']}  objects {c['objects']}  template grasps {c['template_grasps']}  "
        f"target grasps {c['target_grasps']}  pairs {c['pairs']} {c['pairs_by_source']}",
    ]
    for key in ("template", "target"):
        y = manifest["synthesis_yield"][key]
        lines.append(f"synthesis yield ({key}): {y['accepted']}/{y['attempted']} = {y['yield']}")
    lines.append("pairs per category: " + ", ".join(f"{k} {v}" for k, v in c["pairs_per_category"].items()))
    lines.append("pairs per task: " + ", ".join(f"{k} {v}" for k, v in c["pairs_per_task"].items()))
    lines.append("pairs per hand: " + ", ".join(f"{k} {v}" for k, v in c["pairs_per_hand"].items()))
    if c["skipped"]:
        lines.append("skipped items: " + ", ".join(c["skipped"]))
    if manifest.get("missing"):
        lines.append(f"not built yet ({len(manifest['missing'])}): " + ", ".join(manifest["missing"][:10]) +
                     (" ..." if len(manifest["missing"]) > 10 else ""))
    return lines


# ----------------------------------------------------------------------------- geometry helpers
def _label_points(lm, points: np.ndarray) -> np.ndarray:
    """(N, 3) points on the mesh → (N,) label of the closest face."""
    import trimesh

    _, _, tri = trimesh.proximity.closest_point(lm.mesh, points)
    return np.asarray(lm.face_labels)[np.asarray(tri)].astype(np.int64)


def _region_shift(template_centroid: np.ndarray, target_centroid: np.ndarray) -> np.ndarray:
    return np.asarray(target_centroid, dtype=np.float64) - np.asarray(template_centroid, dtype=np.float64)


def _task_free_text(category: str) -> str:
    return f"grasp the {category.replace('_', ' ')}"
