"""The benchmark plan: its cells, in a fixed order, and how shards divide them.

A **cell** is one (table, method, template hand → hand, category, task, object): the method
makes ``profile.grasps`` grasps, evaluated and written as one record
(:func:`cmt_core.bench.cells.run_cell`). ``--shard K/N`` takes the K-th of N contiguous
blocks of the plan (ordered by category, so a shard builds few data items).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

from ..data.dataset import WorkItem
from ..errors import CmtError
from .data import YCB_OBJECTS, BenchData, ycb_root
from .methods import ABLATIONS, METHODS, get_ablation
from .profiles import TEMPLATE_HAND, BenchProfile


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


def shard_cells(cells: Sequence[Cell], shard: tuple[int, int] | None) -> list[Cell]:
    """The K-th of N contiguous blocks of ``cells`` (all of them for None)."""
    if shard is None:
        return list(cells)
    k, n = shard
    lo, hi = (len(cells) * k) // n, (len(cells) * (k + 1)) // n
    return list(cells[lo:hi])
