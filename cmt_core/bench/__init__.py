"""The benchmark harness behind ``cmt bench``: the paper's Tables 1-3 per hand, cross-embodiment
and real objects, resumable and shardable.

- :mod:`~cmt_core.bench.plan`: the cells of a run and how shards divide them;
- :mod:`~cmt_core.bench.data`: each hand's ground-truth dataset and the real YCB scans;
- :mod:`~cmt_core.bench.cells`: running and evaluating one cell (its record);
- :mod:`~cmt_core.bench.runner`: the loop over a shard's cells, resume, merge;
- :mod:`~cmt_core.bench.report`, :mod:`~cmt_core.bench.tables`: the report from the records.
"""

from .methods import ABLATIONS, METHODS, Ablation, align_clouds, get_ablation, train_command
from .profiles import PROFILES, BenchProfile, TransferSettings, get_profile
from .plan import BenchOptions, Cell, plan_cells, shard_cells
from .runner import merge, run_bench
from .tables import bootstrap_mean_interval, wilson_interval

__all__ = [
    "ABLATIONS",
    "METHODS",
    "PROFILES",
    "Ablation",
    "BenchOptions",
    "BenchProfile",
    "Cell",
    "TransferSettings",
    "align_clouds",
    "bootstrap_mean_interval",
    "get_ablation",
    "get_profile",
    "merge",
    "plan_cells",
    "run_bench",
    "shard_cells",
    "train_command",
    "wilson_interval",
]
