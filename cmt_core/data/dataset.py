"""The training-set builder behind ``cmt data build`` (and ``cmt data merge``).

For every (category, task, hand) **work item**:

1. **objects**: the category's fixed template instance (generator seed 0) and its target
   instances (seeds 1..T), each saved as a labelled mesh (``.ply`` + label ``.json``);
2. **clouds**: N surface points with outward normals and the semantic part of each point
   (``.npz``: ``points``, ``normals``, ``labels``, ``part_names``);
3. **template grasps**: analytical synthesis (:mod:`cmt_core.synthesis`) on the template
   with the task's parts, kept only when the simulator accepts them (grasp files, docs/grasp_file.md);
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
   (:func:`cmt_core.maps.pairs.write_map_pair`) with the task's paraphrases as
   ``task_text``. Target grasps synthesised afresh are no transfer of grasp k: they stay
   out of the pairs and are listed under ``excluded`` in the item record;
7. an **item record** (``items/<id>.json``) written last, listing outputs and yields.

Then ``manifest.json`` is rebuilt from every item record under the folder (sorted, no
timestamps), so a folder filled by several shards or resumed runs gets the same manifest as
one uninterrupted run; ``cmt data merge`` does only that step.

The folder's layout is :mod:`cmt_core.data.layout`; profiles are in
:mod:`cmt_core.data.profiles`, the carrying and refining of grasps in
:mod:`cmt_core.data.ground_truth`, the manifest in :mod:`cmt_core.data.manifest`.

Every file is written atomically (:mod:`cmt_core.io`);
an item's outputs that exist and validate are kept on a rerun (resume after interruption).
Everything is deterministic given the settings: seeds derive from
``(seed, stage, category, task, hand, instance)`` by SHA-256.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
import torch

from ..grasp_file import GraspSet, save_grasp_file
from ..io import atomic_write, atomic_write_json, atomic_write_text, parse_shard, stable_seed
from ..synthesis import SynthesisConfig
from ..synthesis.errors import DatasetError, SynthesisError
from .ground_truth import carry_grasps, label_points, load_ground_truth, part_centroid, task_parts, task_synthesis
from .layout import (FORMAT, PAIRING, TASK_FREE, DatasetLayout, Instance, WorkItem, json_ok, npz_ok, read_settings, relative,
                     task_free_text)
from .manifest import build_manifest, summary_lines, write_manifest
from .profiles import PROFILES, DatasetProfile, get_profile, profile_from_dict

__all__ = (
    "DatasetBuilder", "DatasetProfile", "Instance", "WorkItem", "PROFILES", "FORMAT", "PAIRING", "TASK_FREE",
    "build_manifest", "get_profile", "merge", "parse_shard", "profile_from_dict", "read_settings", "stable_seed",
    "summary_lines", "write_manifest",
)


# ----------------------------------------------------------------------------- the builder
class DatasetBuilder(DatasetLayout):
    """Builds (or resumes) a dataset folder. See the module docstring for what it writes.

    ``hands``: registered hand names; ``registry``: a plugin registry (default: a fresh one);
    ``simulator``: a simulator name, ``None`` for the registry's default, or ``"none"`` to keep
    grasps on the geometric filters alone; ``user_meshes``: a folder of user meshes to use
    instead of the generated categories (:mod:`cmt_core.data.user_meshes`).
    ``on_output(kind, path)`` is called after every file written (progress hooks, tests).

    A subclass chooses other instances by overriding :meth:`instance_seeds` (the benchmark
    takes novel targets) and records what it adds in :meth:`settings`.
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

        super().__init__(out)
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

    @classmethod
    def from_folder(cls, out: str | Path, registry=None, **kw) -> "DatasetBuilder":
        """The builder of an existing folder, with the settings of its ``dataset.json``
        (``kw``: what a subclass adds, e.g. ``first_target_seed``)."""
        settings = read_settings(out)
        return cls(out, profile_from_dict(settings["profile"]), settings["hands"], seed=settings["seed"],
                   registry=registry, simulator=None if settings["simulator"] == "default" else settings["simulator"],
                   user_meshes=settings.get("user_meshes"), user_scale=settings.get("user_scale", 1.0),
                   categories=settings["categories"] or None, progress=False, **kw)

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

        for cat in self.categories:
            out[cat] = [Instance(cat, f"{cat}_{s:04d}", s, (lambda c=cat, s=s: generate(c, s))) for s in self.instance_seeds()]
        return out

    def instance_seeds(self) -> list[int]:
        """Generator seeds of a generated category's instances, the template's first
        (``template_seed``, then the next ``targets`` seeds)."""
        p = self.profile
        return [p.template_seed] + list(range(p.template_seed + 1, p.template_seed + 1 + p.targets))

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

    def check_settings(self) -> None:
        """Create the folder and its ``dataset.json``, or refuse a folder built with other settings."""
        self.out.mkdir(parents=True, exist_ok=True)
        path = self.settings_path()
        mine = json.loads(json.dumps(self.settings()))  # as it reads back (tuples → lists)
        if path.is_file():
            theirs = json_ok(path)
            if theirs != mine:
                raise DatasetError(
                    f"{self.out} was built with other settings ({path}); use a new folder, the same "
                    "--profile/--hands/--seed/--simulator, or delete the folder to rebuild"
                )
        else:
            atomic_write_json(path, mine, sort_keys=True)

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
        if npz_ok(path, {"points": (n, 3), "normals": (n, 3), "labels": (n,), "part_names": None}):
            with np.load(path, allow_pickle=False) as z:
                if np.allclose(z["points"], obj.points.numpy(), atol=1e-6):
                    labels = z["labels"].astype(np.int64)
        if labels is None:
            labels = label_points(lm, obj.points.numpy())
            _write_npz(path, points=obj.points.numpy().astype(np.float32), normals=obj.normals.numpy().astype(np.float32),
                       labels=labels, part_names=np.asarray(lm.part_names, dtype=np.str_),
                       category=np.asarray(inst.category), instance=np.asarray(inst.name))
            self._emit("cloud", path)
        self._clouds[key] = (obj, labels, tuple(lm.part_names))
        return self._clouds[key]

    def write_tasks(self, category: str) -> Path:
        path = self.tasks_path(category)
        tasks = [
            {"name": TASK_FREE, "parts": None, "approach": None, "texts": [task_free_text(category)]} if t is None else
            {"name": t.name, "parts": list(t.parts), "approach": t.approach, "texts": list(t.texts)}
            for t in self.tasks_of(category)
        ]
        text = json.dumps({"category": category, "tasks": tasks}, indent=1) + "\n"
        if not path.is_file() or path.read_text() != text:
            atomic_write_text(path, text)
            self._emit("tasks", path)
        return path

    # ------------------------------------------------------------------ grasps
    def synthesis(self, item: WorkItem, inst: Instance, cfg: SynthesisConfig):
        """A :class:`~cmt_core.synthesis.GraspSynthesis` of the item's hand and task on ``inst``."""
        obj, _, _ = self.ensure_cloud(inst)
        return task_synthesis(self.hand(item.hand), obj, inst.labelled(), item.task, cfg, simulator=self.simulator())

    def _save_grasps(self, path: Path, hand, poses, metrics, inst: Instance, item: WorkItem, summary: dict, extra: dict | None = None) -> GraspSet:
        gs = GraspSet.from_poses(
            hand, poses if len(poses) else torch.zeros(0, hand.pose_dim), object_mesh=relative(self.object_path(inst), path.parent),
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
        """The template's grasps for the item (synthesised once, then read back)."""
        hand = self.hand(item.hand)
        path = self.grasp_path(item, inst)
        gs = load_ground_truth(path, hand)
        if gs is not None:
            return gs
        synth = self.synthesis(item, inst, self.profile.synthesis)
        res = synth.run(self.profile.grasps, seed=stable_seed(self.seed, "template", item.id, inst.name))
        return self._save_grasps(path, hand, res.poses, res.metrics, inst, item, res.summary(), {"role": "template"})

    def target_grasps(self, item: WorkItem, template: Instance, inst: Instance, tgs: GraspSet) -> GraspSet:
        """Ground truth on a target: carried template grasps, refined; fresh where none passed
        (:func:`~cmt_core.data.ground_truth.carry_grasps`)."""
        hand = self.hand(item.hand)
        path = self.grasp_path(item, inst)
        gs = load_ground_truth(path, hand)
        if gs is not None:
            return gs
        p = self.profile
        extra = {"role": "target", "template": template.name}
        if len(tgs.grasps) == 0:
            return self._save_grasps(path, hand, [], [], inst, item, {"attempted": 0, "accepted": 0, "yield": 0.0}, extra)
        parts = task_parts(item.task)
        shift = (np.asarray(part_centroid(inst.labelled(), parts), dtype=np.float64)
                 - np.asarray(part_centroid(template.labelled(), parts), dtype=np.float64))
        poses, mets, summary = carry_grasps(
            self.synthesis(item, inst, p.synthesis), tgs.poses(hand), shift, refine_steps=p.refine_steps,
            refine_copies=p.refine_copies, fresh_fallback=p.fresh_fallback,
            seed=stable_seed(self.seed, "target", item.id, inst.name),
        )
        return self._save_grasps(path, hand, poses, mets, inst, item, summary, extra)

    # ------------------------------------------------------------------ maps and pairs
    def ensure_maps(self, item: WorkItem, inst: Instance, gs: GraspSet) -> dict[str, np.ndarray]:
        from ..maps import maps_from_hand

        hand = self.hand(item.hand)
        n = self.profile.num_points
        k = len(gs.grasps)
        path = self.maps_path(item, inst)
        shapes = {"contact": (k, n), "part": (k, n), "direction": (k, n, 3)}
        if npz_ok(path, shapes):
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
        _write_npz(path, **out)
        self._emit("maps", path)
        return out

    def ensure_pair(self, item: WorkItem, template: Instance, tmaps, t_row: int, target: Instance, amaps, a_row: int,
                    k_template: int) -> Path:
        """One pair file: row ``t_row`` of ``template``'s maps → row ``a_row`` of ``target``'s,
        both versions of template grasp ``k_template``. Kept when it exists and validates."""
        from ..maps.pairs import make_map_pair, pair_shapes, write_map_pair

        path = self.pair_path(item, template, target, k_template)
        n = self.profile.num_points
        shapes: dict = dict(pair_shapes(n))
        shapes["task_text"] = None
        if npz_ok(path, shapes):
            return path
        tcloud, _, _ = self.ensure_cloud(template)
        acloud, _, _ = self.ensure_cloud(target)
        texts = [task_free_text(item.category)] if item.task is None else list(item.task.texts)
        sample = make_map_pair(
            tcloud.points.numpy(), tmaps["contact"][t_row], tmaps["part"][t_row], tmaps["direction"][t_row],
            acloud.points.numpy(), amaps["contact"][a_row], amaps["part"][a_row], amaps["direction"][a_row],
            texts[0], target_object=f"{target.category}/{target.name}",
        )
        write_map_pair(path, sample, texts, template_object=f"{template.category}/{template.name}")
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
                    records.append({"file": self.rel(path), "template": t_inst.name, "target": a_inst.name,
                                    "template_grasp": k, "source": "carried"})
        return records

    # ------------------------------------------------------------------ one work item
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
                record["template"] = {"object": template.name, "grasps": self.rel(self.grasp_path(item, template)),
                                      "maps": self.rel(self.maps_path(item, template)),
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
                    entry.update(grasps=self.rel(self.grasp_path(item, inst)), maps=self.rel(self.maps_path(item, inst)),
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
        atomic_write_json(self.item_path(item), record, sort_keys=True)
        self._emit("item", self.item_path(item))
        return record

    def item_done(self, item: WorkItem) -> bool:
        """The item's record is there, of the current pairing, and every file it lists exists."""
        rec = json_ok(self.item_path(item))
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
        self.check_settings()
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
            if not self.item_done(item):
                if limit is not None and done >= limit:
                    break
                self.run_item(item)
                done += 1
            if bar is not None:
                bar.update(1)
        if bar is not None:
            bar.close()
        return write_manifest(self.out, [it.id for it in plan])


def merge(out: str | Path, registry=None) -> dict:
    """Rebuild ``manifest.json`` from the item records of every shard (``cmt data merge``).

    The expected items are re-planned from ``dataset.json``, so a missing shard shows in
    ``missing``."""
    builder = DatasetBuilder.from_folder(out, registry=registry)
    return write_manifest(builder.out, [it.id for it in builder.plan()])


def _write_npz(path: Path, **arrays: np.ndarray) -> None:
    """An uncompressed ``.npz`` of ``arrays``, written atomically."""
    atomic_write(path, lambda fh: np.savez(fh, **arrays))
