"""The benchmark's data: each hand's ground-truth dataset, and where the real YCB scans are.

The generated objects' ground truth is a :class:`~cmt_core.data.dataset.DatasetBuilder`
folder per hand whose targets are novel instances (:class:`BenchDatasetBuilder`), or an
existing ``cmt data build`` folder used read-only (:class:`BenchData`).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from ..data.dataset import DatasetBuilder, DatasetProfile, WorkItem, read_settings
from ..errors import CmtError
from .profiles import BenchProfile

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


# ----------------------------------------------------------------------------- ground truth
class BenchDatasetBuilder(DatasetBuilder):
    """The ground-truth dataset of a benchmark: as :class:`DatasetBuilder`, but the targets
    are the novel instances ``first_target_seed ..`` (never in the training set)."""

    def __init__(self, out, profile: DatasetProfile, hands, *, first_target_seed: int, **kw):
        self.first_target_seed = int(first_target_seed)
        super().__init__(out, profile, hands, **kw)

    def instance_seeds(self) -> list[int]:
        p = self.profile
        return [p.template_seed] + list(range(self.first_target_seed, self.first_target_seed + p.targets))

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
        if not b.item_done(item):
            if self.located:
                return None
            b.check_settings()
            b.run_item(item)
        return json.loads(path.read_text())


def _located_builder(root: Path, registry) -> DatasetBuilder:
    """The builder of an existing dataset folder (a benchmark's own, or ``cmt data build`` output)."""
    settings = read_settings(root)
    if "first_target_seed" in settings:
        return BenchDatasetBuilder.from_folder(root, registry, first_target_seed=settings["first_target_seed"])
    return DatasetBuilder.from_folder(root, registry)
