"""The benchmark loop: plan the cells, build or find the data, run each cell once, merge.

A **cell** is one (table, method, template hand → hand, category, task, object): the
method makes ``profile.grasps`` grasps, which are evaluated (penetration, coverage, contact
error against the dataset's ground-truth grasps, every simulator protocol) and written as one
**record** ``OUT/records/<key>.json`` (atomically). A rerun skips cells whose record exists
(resume); ``--shard K/N`` takes the K-th of N contiguous blocks of the fixed plan (ordered by
category, so a shard builds few data items); :func:`merge` builds the report from whatever
records exist, from any number of shards.

Layout under ``OUT``::

    settings.json          profile, hands, checkpoint, ablations (a rerun must match)
    data/<hand>/           ground-truth dataset per hand (DatasetBuilder, resumable)
    records/<key>.json     one per cell
    runs/<shard>-<n>.json  wall time and cells run by each run of each shard
    report.md, figures/*.png, tables.json
"""

from __future__ import annotations

import json
import os
import platform
import sys
import time
import traceback
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
import torch

from ..data.dataset import DatasetBuilder, DatasetProfile, WorkItem, stable_seed
from ..errors import CmtError
from ..grasp_file import atomic_write_text
from .methods import ABLATIONS, METHODS, get_ablation, run_method
from .profiles import TEMPLATE_HAND, BenchProfile

RECORD_FORMAT = "cmt-bench-record/1"
DATA_SIMULATOR = "geometry"  #: the data build's acceptance simulator (as the shipped dataset's)

#: real YCB objects (``objects/ycb`` of the reference data, see :func:`ycb_root`) per
#: category, with the axis their longest extent is turned onto (the category's canonical
#: long axis; None: left as scanned, z up). Objects are centred on their bounding-box centre.
YCB_OBJECTS: dict[str, tuple[tuple[str, str | None], ...]] = {
    "mug": (("025_mug", None),),
    "bowl": (("024_bowl", None),),
    "cup": (("065-a_cups", None), ("065-d_cups", None), ("065-g_cups", None)),
    "bottle": (("006_mustard_bottle", "z"), ("021_bleach_cleanser", "z")),
    "hammer": (("048_hammer", "z"),),
    "knife": (("032_knife", "x"),),
    "screwdriver": (("043_phillips_screwdriver", "x"), ("044_flat_screwdriver", "x")),
    "power_drill": (("035_power_drill", None),),
}


#: environment variable naming the root of the third-party reference data (YCB in ``objects/ycb``)
REFERENCE_ENV = "CMT_REFERENCE_DIR"
#: environment variable naming the YCB folder itself
YCB_ENV = "CMT_YCB"


def ycb_root(ycb: str | Path | None = None, reference: str | Path | None = None) -> Path | None:
    """The folder of the real YCB scans (``<id>/nontextured.stl``), or None when none is named.

    First of: ``ycb``; ``reference/objects/ycb``; ``$CMT_YCB``; ``$CMT_REFERENCE_DIR/objects/ycb``.
    With none of them the real-object tables stay empty.
    """
    if ycb is not None:
        return Path(ycb)
    if reference is not None:
        return Path(reference) / "objects" / "ycb"
    env = os.environ.get(YCB_ENV, "").strip()
    if env:
        return Path(env)
    env = os.environ.get(REFERENCE_ENV, "").strip()
    return Path(env) / "objects" / "ycb" if env else None


# ----------------------------------------------------------------------------- cells
@dataclass(frozen=True)
class Cell:
    """One unit of work and of resumption (see the module docstring)."""

    table: str  #: "main" (Tables 1-2) | "ablation" (Table 3) | "cross" | "real"
    method: str  #: one of :data:`~cmt_core.bench.methods.METHODS`
    hand: str
    template_hand: str
    category: str
    split: str  #: "seen" | "unseen"
    task: str  #: task slug
    task_text: str
    task_parts: tuple[str, ...] | None
    approach: str | None
    object: str  #: instance name or YCB id
    source: str  #: "generated" | "ycb"
    mesh: str  #: object mesh path
    template_grasps: str  #: template grasp file (data/<hand>/grasps/...)
    template_object: str  #: template mesh
    template_cloud: str  #: template cloud npz (points, normals)
    cloud: str | None  #: target cloud npz of the data set (generated objects)
    gt_maps: str | None  #: ground-truth maps npz of the target (for the contact error)
    grasps: int
    ablation: str | None = None
    long_axis: str | None = None  #: YCB only, see :data:`YCB_OBJECTS`

    @property
    def key(self) -> str:
        m = self.ablation or self.method
        return f"{self.table}__{m}__{self.template_hand}-{self.hand}__{self.category}__{self.task}__{self.object}"


# ----------------------------------------------------------------------------- data
class BenchDatasetBuilder(DatasetBuilder):
    """The ground-truth dataset of a benchmark: as :class:`DatasetBuilder`, but the targets
    are the novel instances ``first_target_seed ..`` (never in the training set)."""

    def __init__(self, out, profile: DatasetProfile, hands, *, first_target_seed: int, **kw):
        self.first_target_seed = int(first_target_seed)
        super().__init__(out, profile, hands, **kw)

    def _instances(self):
        from ..data.categories import generate
        from ..data.dataset import Instance

        p = self.profile
        out = {}
        for cat in self.categories:
            seeds = [p.template_seed] + list(range(self.first_target_seed, self.first_target_seed + p.targets))
            out[cat] = [Instance(cat, f"{cat}_{s:04d}", s, (lambda c=cat, s=s: generate(c, s))) for s in seeds]
        return out

    def settings(self) -> dict:
        return dict(super().settings(), first_target_seed=self.first_target_seed)


class BenchData:
    """Where each hand's ground truth lives: ``ROOT/<hand>/`` built by :class:`BenchDatasetBuilder`
    (resumable), or ``ROOT`` itself when it already is a dataset of that hand (``cmt data
    build`` output; then used read-only, and its targets may have been training instances)."""

    def __init__(self, root: str | Path, profile: BenchProfile, registry, *, progress: bool = False):
        self.root = Path(root)
        self.profile = profile
        self.registry = registry
        self.progress = progress
        self._builders: dict[str, DatasetBuilder] = {}
        self.located = (self.root / "dataset.json").is_file()

    def builder(self, hand: str) -> DatasetBuilder:
        if hand in self._builders:
            return self._builders[hand]
        if self.located:
            b = _located_builder(self.root, self.registry)
            if hand not in b.hand_names:
                raise CmtError(f"the dataset {self.root} has no {hand!r} grasps (hands {b.hand_names}); pass another --data")
        else:
            b = BenchDatasetBuilder(self.root / hand, self.profile.data, [hand], first_target_seed=self.profile.first_target_seed,
                                    registry=self.registry, simulator=DATA_SIMULATOR, categories=self.profile.categories,
                                    progress=False)
        self._builders[hand] = b
        return b

    def ensure(self, b: DatasetBuilder, item: WorkItem) -> dict | None:
        """The item record, building the item first when needed (never for located data)."""
        path = b.item_path(item)
        if not b._item_done(item):
            if self.located:
                return None
            b.out.mkdir(parents=True, exist_ok=True)
            b._check_settings()
            b.run_item(item)
        return json.loads(path.read_text())


def _located_builder(root: Path, registry) -> DatasetBuilder:
    from ..data.dataset import _synthesis_from_dict

    s = json.loads((root / "dataset.json").read_text())
    p = s["profile"]
    prof = DatasetProfile(name=p["name"], categories=tuple(p["categories"]) if p["categories"] else None, targets=p["targets"],
                          tasks=p["tasks"], grasps=p["grasps"], num_points=p["num_points"],
                          synthesis=_synthesis_from_dict(p["synthesis"]), refine_steps=p["refine_steps"],
                          refine_copies=p["refine_copies"], template_seed=p["template_seed"])
    kw = dict(registry=registry, simulator=None if s["simulator"] == "default" else s["simulator"],
              categories=s["categories"] or None, progress=False)
    if "first_target_seed" in s:
        return BenchDatasetBuilder(root, prof, s["hands"], first_target_seed=s["first_target_seed"], **kw)
    return DatasetBuilder(root, prof, s["hands"], **kw)


# ----------------------------------------------------------------------------- the plan
@dataclass
class BenchOptions:
    """Everything a run needs besides the profile (what ``cmt bench`` parses)."""

    out: Path
    hands: tuple[str, ...]
    data: Path
    checkpoint: str | None = None  #: None: $CMT_CHECKPOINT or the shipped model
    ablations: Path | None = None  #: folder with one checkpoint sub-folder per ablation
    simulator: str | None = None  #: None: the best available
    ycb: Path | None = None  #: the YCB scans' folder (see :func:`ycb_root`)
    command: str = ""
    progress: bool = True
    reference: Path | None = None  #: root of the reference data, YCB in ``objects/ycb`` (see :func:`ycb_root`)

    def ycb_root(self) -> Path | None:
        return ycb_root(self.ycb, self.reference)

    def ablation_checkpoint(self, name: str) -> Path | None:
        """The trained checkpoint of an ablation, or None ("not trained")."""
        a = get_ablation(name)
        if not a.needs_training:
            return None
        if self.ablations is None:
            return None
        d = self.ablations / name
        if not d.exists():
            return None
        from ..diffusion.checkpoint import resolve_checkpoint

        try:
            return resolve_checkpoint(d)
        except CmtError:
            return None


def _split(category: str) -> str:
    from ..data.categories import get_category

    return get_category(category).split


def plan_cells(profile: BenchProfile, opts: BenchOptions, data: BenchData) -> list[Cell]:
    """Every cell of the run, in a fixed order (table group, category, task, object, hand, method)."""
    cells: list[Cell] = []
    available = [a.name for a in ABLATIONS if not a.needs_training or opts.ablation_checkpoint(a.name) is not None]
    ycb = opts.ycb_root()
    cross_hands = [h for h in profile.cross_hands if h != TEMPLATE_HAND]
    for cat in profile.categories:
        split = _split(cat)
        for hand in opts.hands:
            b = data.builder(hand)
            if cat not in b.instances:
                continue
            insts = b.instances[cat]
            template, targets = insts[0], insts[1:]
            for task in b.tasks_of(cat):
                item = WorkItem(cat, task, hand)
                common = dict(
                    category=cat, split=split, task=item.task_slug, task_text=task.text if task else f"grasp the {cat}",
                    task_parts=None if task is None else tuple(task.parts), approach=None if task is None else task.approach,
                    template_grasps=str(b.grasp_path(item, template)), template_object=str(b.object_path(template)),
                    template_cloud=str(b.cloud_path(template)), grasps=profile.grasps,
                )
                for j, inst in enumerate(targets):
                    obj = dict(object=inst.name, source="generated", mesh=str(b.object_path(inst)), cloud=str(b.cloud_path(inst)),
                               gt_maps=str(b.maps_path(item, inst)))
                    for m in METHODS:
                        cells.append(Cell("main", m, hand, hand, **common, **obj))
                    if split == "seen" and (profile.ablation_objects <= 0 or j < profile.ablation_objects):
                        for name in available:
                            cells.append(Cell("ablation", "ours", hand, hand, **common, **obj, ablation=name))
                    if hand == TEMPLATE_HAND and split == "seen":
                        for h2 in cross_hands:
                            for m in ("nn_transfer", "ours_contact", "ours"):
                                cells.append(Cell("cross", m, h2, hand, **common, **obj))
                if task is not None and task is b.tasks_of(cat)[0] and profile.real_objects > 0 and ycb is not None:
                    for ycb_id, axis in YCB_OBJECTS.get(cat, ()):
                        mesh = ycb / ycb_id / "nontextured.stl"
                        if not mesh.is_file():
                            continue  # real objects absent: the table says so
                        obj = dict(object=ycb_id, source="ycb", mesh=str(mesh), cloud=None, gt_maps=None, long_axis=axis)
                        for m in METHODS:
                            cells.append(Cell("real", m, hand, hand, **common, **obj))
    # the real-object and cross-embodiment caps keep the first objects in category order
    for table, cap in (("real", profile.real_objects), ("cross", profile.cross_objects)):
        ids: list[str] = []
        for c in cells:
            if c.table == table and c.object not in ids:
                ids.append(c.object)
        keep = set(ids[:cap])
        cells = [c for c in cells if c.table != table or c.object in keep]
    keys = [c.key for c in cells]
    if len(set(keys)) != len(keys):
        raise CmtError("internal: duplicate benchmark cells")
    return cells


def parse_shard(text: str | None) -> tuple[int, int] | None:
    from ..data.dataset import parse_shard as _p

    return _p(text)


def shard_cells(cells: Sequence[Cell], shard: tuple[int, int] | None) -> list[Cell]:
    """The K-th of N contiguous blocks of ``cells`` (all of them for None)."""
    if shard is None:
        return list(cells)
    k, n = shard
    lo, hi = (len(cells) * k) // n, (len(cells) * (k + 1)) // n
    return list(cells[lo:hi])


# ----------------------------------------------------------------------------- context
class BenchContext:
    """Loaded hands, pipelines and clouds shared by the cells of one run."""

    def __init__(self, profile: BenchProfile, opts: BenchOptions, registry):
        from ..recovery.config import RecoveryConfig

        self.profile = profile
        self.opts = opts
        self.registry = registry
        self._hands: dict = {}
        self._pipes: dict = {}
        self._clouds: dict = {}
        self.recovery_config = RecoveryConfig(steps=profile.transfer.recovery_steps, restarts=profile.transfer.recovery_restarts)
        spec, note = registry.choose_simulator(opts.simulator)
        self.simulator_name = spec.name
        self.simulator_note = note
        self._sim = None

    def seed(self, cell: Cell) -> int:
        return stable_seed(self.profile.seed, cell.key)

    def hand(self, name: str):
        if name not in self._hands:
            self._hands[name] = self.registry.load_hand(name, device=self.profile.device)
        return self._hands[name]

    def simulator(self):
        if self._sim is None:
            self._sim = self.registry.load_simulator(self.simulator_name)
        return self._sim

    def checkpoint_for(self, ablation) -> str | None:
        if ablation is None or not ablation.needs_training:
            return self.opts.checkpoint
        ck = self.opts.ablation_checkpoint(ablation.name)
        if ck is None:
            raise CmtError(f"ablation {ablation.name!r} is not trained")
        return str(ck)

    def pipeline(self, ablation):
        """A :class:`TransferPipeline` for the main model (``ablation`` None) or an ablation."""
        from ..transfer import TransferConfig, TransferPipeline

        key = None if ablation is None else ablation.name
        if key not in self._pipes:
            t = self.profile.transfer
            cfg = TransferConfig(num_points=t.num_points, steps=t.sampler_steps, recovery=self.recovery_config,
                                 use_filter=True if ablation is None else ablation.use_filter)
            pipe = TransferPipeline(checkpoint=self.checkpoint_for(ablation), registry=self.registry,
                                    device=self.profile.device, config=cfg)
            pipe._hands = self._hands  # share loaded hands
            self._pipes[key] = pipe
        return self._pipes[key]

    # ------------------------------------------------------------------ objects
    def mesh(self, cell: Cell):
        key = ("mesh", cell.mesh)
        if key not in self._clouds:
            import trimesh

            from ..objects.cloud import _prepare_mesh

            m = trimesh.load(cell.mesh, force="mesh")
            if cell.source == "ycb":
                m = _canonical_pose(m, cell.long_axis)
            self._clouds[key] = _prepare_mesh(m, f"object {Path(cell.mesh).name!r}", 1.0)
        return self._clouds[key]

    def _npz_cloud(self, path: str, mesh):
        from ..objects.cloud import ObjectCloud

        with np.load(path, allow_pickle=False) as z:
            return ObjectCloud(torch.as_tensor(z["points"], dtype=torch.float32), torch.as_tensor(z["normals"], dtype=torch.float32),
                               mesh=mesh, source=path)

    def eval_cloud(self, cell: Cell):
        """The target's evaluation cloud: the data set's (the GT maps' points) or, for a
        real object, ``eval_points`` fresh samples."""
        key = ("eval", cell.mesh)
        if key not in self._clouds:
            from ..objects.cloud import ObjectCloud

            mesh = self.mesh(cell)
            if cell.cloud is not None and Path(cell.cloud).is_file():
                self._clouds[key] = self._npz_cloud(cell.cloud, mesh)
            else:
                self._clouds[key] = ObjectCloud.from_mesh(mesh, self.profile.eval_points, seed=0, source=cell.mesh)
        return self._clouds[key]

    def transfer_cloud(self, cell: Cell, n: int | None = None):
        """The target as the transfer methods see it: ``n`` points (the model's N)."""
        from ..objects.cloud import ObjectCloud

        n = int(n or self.profile.transfer.num_points or self.profile.eval_points)
        key = ("transfer", cell.mesh, n)
        if key not in self._clouds:
            self._clouds[key] = ObjectCloud.from_mesh(self.mesh(cell), n, seed=0, source=cell.mesh)
        return self._clouds[key]

    def template_cloud(self, cell: Cell):
        key = ("template", cell.template_cloud)
        if key not in self._clouds:
            import trimesh

            self._clouds[key] = self._npz_cloud(cell.template_cloud, trimesh.load(cell.template_object, force="mesh"))
        return self._clouds[key]


def _canonical_pose(mesh, long_axis: str | None):
    """Centre a scanned mesh on its bounding-box centre and turn its longest extent onto
    ``long_axis`` (a coarse stand-in for the category's canonical frame)."""
    m = mesh.copy()
    m.apply_translation(-(m.bounds[0] + m.bounds[1]) / 2)
    if long_axis is not None:
        src = int(np.argmax(m.bounds[1] - m.bounds[0]))
        dst = "xyz".index(long_axis)
        if src != dst:
            rot = np.eye(3)
            rot[[src, dst]] = rot[[dst, src]]  # swap two axes (a reflection) ...
            rot[3 - src - dst] *= -1  # ... and flip the third: a proper rotation
            tf = np.eye(4)
            tf[:3, :3] = rot
            m.apply_transform(tf)
    return m


# ----------------------------------------------------------------------------- one cell
def evaluate_cell(ctx: BenchContext, cell: Cell, poses: torch.Tensor) -> tuple[list[dict], float]:
    """Per-grasp figures (penetration, coverage, contact error, one success per protocol)
    and the simulation's wall time."""
    from ..maps import maps_from_hand
    from ..metrics import contact_error, evaluate_grasps
    from ..sim.parallel import EvaluationJob, evaluate_parallel

    hand = ctx.hand(cell.hand)
    cloud = ctx.eval_cloud(cell)
    poses = poses.to(hand.device, hand.dtype)
    with torch.no_grad():
        state = hand.forward(poses)
        gm = evaluate_grasps(hand, state, cloud.points, cloud.sdf())
        rows = gm.to_dicts()
        gt = _gt_contact(cell, cloud.num_points)
        if gt is not None:
            got = maps_from_hand(hand, state, cloud.points, cloud.normals).contact
            err = torch.stack([contact_error(got, g) for g in torch.as_tensor(gt)], 1).amin(1)  # nearest GT grasp
            for r, e in zip(rows, err.tolist()):
                r["contact_error"] = float(e)
    t0 = time.perf_counter()
    for prot in ctx.profile.protocols:
        job = EvaluationJob(hand=hand.name, simulator=ctx.simulator_name, protocol=prot, seed=ctx.seed(cell),
                            trials=ctx.profile.lift_trials if prot == "lift" else None)
        res = evaluate_parallel(ctx.registry, job, poses.detach().cpu(), cloud.mesh, hand=hand, simulator=ctx.simulator())
        for r, s in zip(rows, res):
            r[f"{prot}_success"] = bool(s.success)
            r[f"{prot}_trial_rate"] = float(s.success_rate)
            if s.error:
                r[f"{prot}_error"] = s.error
    return rows, time.perf_counter() - t0


def _gt_contact(cell: Cell, n: int) -> np.ndarray | None:
    if cell.gt_maps is None or not Path(cell.gt_maps).is_file():
        return None
    with np.load(cell.gt_maps, allow_pickle=False) as z:
        c = z["contact"].astype(np.float32)
    if c.ndim != 2 or c.shape[0] == 0 or c.shape[1] != n:
        return None
    return c


def run_cell(ctx: BenchContext, data: BenchData, cell: Cell) -> dict:
    """Build the cell's data item if needed, run its method, evaluate; the record (a dict)."""
    rec = {"format": RECORD_FORMAT, "key": cell.key, "cell": asdict(cell), "seed": ctx.seed(cell),
           "simulator": ctx.simulator_name, "protocols": list(ctx.profile.protocols)}
    t0 = time.perf_counter()
    try:
        b = data.builder(cell.template_hand)
        task = next((t for t in b.tasks_of(cell.category) if (t.name if t else "any") == cell.task), None)
        item_rec = data.ensure(b, WorkItem(cell.category, task, cell.template_hand))
        reason = None
        if item_rec is None:
            reason = f"data item {cell.category}/{cell.task}/{cell.template_hand} is missing from {data.root}"
        elif "skipped" in item_rec and cell.method != "analytical":
            reason = f"data item skipped: {item_rec['skipped']}"
        elif cell.source == "generated":
            t = next((t for t in item_rec.get("targets", []) if t["object"] == cell.object), None)
            if t is None or "skipped" in t:
                reason = f"target {cell.object}: {t.get('skipped') if t else 'not in the data item'}"
        needs_template = cell.method != "analytical"  # the analytical baseline works on the target alone
        if reason is None and needs_template and not Path(cell.template_grasps).is_file():
            reason = f"no template grasp file {cell.template_grasps}"
        if reason is None and needs_template and item_rec.get("template", {}).get("kept", 1) == 0:
            reason = "the template synthesis kept no grasp"
        if reason is not None:
            rec.update(status="skipped", reason=reason)
            return rec
        out = run_method(ctx, cell)
        rows, sim_s = evaluate_cell(ctx, cell, out.poses)
        rec.update(status="ok", grasps=rows, method_seconds=round(out.seconds, 4),
                   seconds_per_grasp=out.seconds / max(1, len(rows)), simulation_seconds=round(sim_s, 4), info=out.info)
    except Exception as exc:  # one failing cell must not end a long run; the report lists it
        if isinstance(exc, KeyboardInterrupt):
            raise
        rec.update(status="failed", reason=f"{type(exc).__name__}: {exc}", traceback=traceback.format_exc(limit=6))
    finally:
        rec["wall_seconds"] = round(time.perf_counter() - t0, 4)
    return rec


# ----------------------------------------------------------------------------- the run
def record_path(out: Path, cell: Cell) -> Path:
    return out / "records" / f"{cell.key}.json"


def load_records(out: Path) -> list[dict]:
    recs = []
    for p in sorted((out / "records").glob("*.json")):
        try:
            r = json.loads(p.read_text())
        except (OSError, ValueError):
            continue  # a damaged record is redone by the next run
        if r.get("format") == RECORD_FORMAT:
            recs.append(r)
    return recs


def _record_ok(path: Path) -> bool:
    try:
        return json.loads(path.read_text()).get("format") == RECORD_FORMAT
    except (OSError, ValueError):
        return False


def settings_doc(profile: BenchProfile, opts: BenchOptions) -> dict:
    ablations = {}
    for a in ABLATIONS:
        ck = opts.ablation_checkpoint(a.name)
        ablations[a.name] = {"label": a.label, "needs_training": a.needs_training, "checkpoint": None if ck is None else str(ck)}
    return {"format": "cmt-bench/1", "profile": profile.describe(), "hands": list(opts.hands), "data": str(opts.data),
            "checkpoint": opts.checkpoint, "ablations_dir": None if opts.ablations is None else str(opts.ablations),
            "ablations": ablations, "simulator": opts.simulator}


def _check_settings(out: Path, doc: dict) -> None:
    path = out / "settings.json"
    mine = json.loads(json.dumps(doc))
    if path.is_file():
        theirs = json.loads(path.read_text())
        same = {k: theirs.get(k) for k in ("profile", "hands", "data", "simulator")} == {k: mine.get(k) for k in ("profile", "hands", "data", "simulator")}
        if not same:
            raise CmtError(f"{out} holds a benchmark with other settings ({path}); use a new --out, the same "
                           "--profile/--hands/--data/--simulator, or delete the folder")
    atomic_write_text(path, json.dumps(mine, indent=1, sort_keys=True) + "\n")  # ablations may have appeared


def run_bench(profile: BenchProfile, opts: BenchOptions, *, shard: tuple[int, int] | None = None, registry=None,
              limit: int | None = None, on_record: Callable[[dict], None] | None = None) -> dict:
    """Run this shard's cells that have no record yet, then merge every record into the report.

    Returns ``{"planned", "mine", "ran", "skipped_existing", "report", "wall_seconds", ...}``."""
    from ..plugins import build_registry

    t_start = time.perf_counter()
    registry = registry if registry is not None else build_registry()
    for h in opts.hands:
        registry.hand_spec(h)  # UnknownHandError names the registered hands
    out = Path(opts.out)
    out.mkdir(parents=True, exist_ok=True)
    _check_settings(out, settings_doc(profile, opts))
    torch.manual_seed(profile.seed)
    data = BenchData(opts.data, profile, registry, progress=opts.progress)
    cells = plan_cells(profile, opts, data)
    ycb = opts.ycb_root()
    if profile.real_objects > 0 and ycb is None:
        print(f"cmt bench: no reference data named (--reference DIR or ${REFERENCE_ENV}, or --ycb DIR or ${YCB_ENV}): "
              "the real-object tables stay empty", file=sys.stderr)
    elif profile.real_objects > 0 and not ycb.is_dir():
        print(f"cmt bench: no YCB scans at {ycb} (from --ycb/--reference, ${YCB_ENV} or ${REFERENCE_ENV}): "
              "the real-object tables stay empty", file=sys.stderr)
    mine = shard_cells(cells, shard)
    todo = [c for c in mine if not _record_ok(record_path(out, c))]
    ctx = BenchContext(profile, opts, registry)
    bar = None
    if opts.progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(mine), initial=len(mine) - len(todo), desc="cmt bench", unit="cell", file=sys.stderr)
    ran = 0
    try:
        for cell in todo:
            if limit is not None and ran >= limit:
                break
            if bar is not None:
                bar.set_postfix_str(f"{cell.ablation or cell.method} {cell.hand} {cell.object}")
            rec = run_cell(ctx, data, cell)
            atomic_write_text(record_path(out, cell), json.dumps(rec, indent=1) + "\n")
            ran += 1
            if on_record is not None:
                on_record(rec)
            if bar is not None:
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    wall = time.perf_counter() - t_start
    tag = "all" if shard is None else f"{shard[0]}of{shard[1]}"
    run_doc = {"shard": tag, "cells": len(mine), "ran": ran, "wall_seconds": round(wall, 2), "command": opts.command,
               "finished": time.strftime("%Y-%m-%d %H:%M:%S")}
    n = len(list((out / "runs").glob(f"{tag}-*.json"))) if (out / "runs").is_dir() else 0
    atomic_write_text(out / "runs" / f"{tag}-{n:03d}.json", json.dumps(run_doc, indent=1) + "\n")  # one per run
    report = merge(out, profile, opts, cells=cells, simulator_note=ctx.simulator_note, simulator_name=ctx.simulator_name)
    return {"planned": len(cells), "mine": len(mine), "ran": ran, "skipped_existing": len(mine) - len(todo) if limit is None else None,
            "wall_seconds": round(wall, 2), "report": str(report["path"]), "complete": report["complete"],
            "tables": report["tables"]}


def merge(out: Path, profile: BenchProfile, opts: BenchOptions, *, cells: Sequence[Cell] | None = None, registry=None,
          simulator_note: str | None = None, simulator_name: str | None = None) -> dict:
    """Build ``OUT/report.md`` (and figures, ``tables.json``) from every record under ``OUT``."""
    from .report import write_report

    out = Path(out)
    if cells is None:
        from ..plugins import build_registry

        registry = registry if registry is not None else build_registry()
        cells = plan_cells(profile, opts, BenchData(opts.data, profile, registry))
    records = load_records(out)
    planned = {c.key for c in cells}
    records = [r for r in records if r["key"] in planned]
    return write_report(out, profile, opts, records, cells, simulator_note=simulator_note, simulator_name=simulator_name)


def environment() -> dict:
    """Versions and machine, for the report."""
    from .. import __version__

    env = {"cmt": __version__, "python": platform.python_version(), "torch": torch.__version__, "numpy": np.__version__}
    for mod in ("sapien", "trimesh", "scipy"):
        try:
            env[mod] = __import__(mod).__version__
        except Exception:
            env[mod] = "not installed"
    env["platform"] = platform.platform()
    env["machine"] = platform.machine()
    env["processor"] = platform.processor() or "unknown"
    env["cpu_count"] = os.cpu_count()
    try:
        env["cpu_affinity"] = len(os.sched_getaffinity(0))
    except AttributeError:
        pass
    env["torch_threads"] = torch.get_num_threads()
    env["omp_num_threads"] = os.environ.get("OMP_NUM_THREADS")
    env["cuda"] = torch.cuda.get_device_name(0) if torch.cuda.is_available() else None
    return env
