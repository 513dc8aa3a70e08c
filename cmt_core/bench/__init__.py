"""The benchmark harness behind ``cmt bench``: the paper's Tables 1-3 per hand, cross-embodiment
and real objects, resumable and shardable (see :mod:`cmt_core.bench.runner`)."""

from .methods import ABLATIONS, METHODS, Ablation, align_clouds, get_ablation, train_command
from .profiles import PROFILES, BenchProfile, TransferSettings, get_profile
from .runner import BenchOptions, Cell, merge, plan_cells, run_bench, shard_cells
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
