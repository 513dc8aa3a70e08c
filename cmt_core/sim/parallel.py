"""Evaluating many grasps: in chunks with progress, optionally over worker processes.

Workers are started with the ``spawn`` method (safe with torch and PhysX, same on every OS)
and each rebuilds the registry from the *same plugin modules* as the parent's registry, then
loads the hand and the simulator once. Grasps are split into contiguous chunks and results
come back in input order; every grasp's verdict depends only on its pose, the object, the
protocol and the seed, so the results do not depend on the number of workers.
"""

from __future__ import annotations

import importlib
import multiprocessing as mp
import types
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import torch

from .object_geometry import given_pieces
from .result import GraspResult

DEFAULT_CHUNK = 4  #: grasps per task (progress granularity, load balance)


@dataclass(frozen=True)
class EvaluationJob:
    """What every worker needs to evaluate its grasps (all picklable)."""

    hand: str  #: registered hand name
    simulator: str  #: registered simulator name
    protocol: str = "lift"
    seed: int = 0
    trials: int | None = None
    simulator_options: dict = field(default_factory=dict)  #: e.g. mass, density, friction (:mod:`.physics`)
    hand_options: dict = field(default_factory=dict)
    protocol_options: dict = field(default_factory=dict)  #: protocol field overrides (:func:`.protocols.get_protocol`)

    def protocol_arg(self):
        """What ``simulator.evaluate`` gets as ``protocol``: the name, or the protocol object
        when there are overrides (simulators written for names keep working without them)."""
        if not self.protocol_options:
            return self.protocol
        from .protocols import get_protocol

        return get_protocol(self.protocol, self.trials, **self.protocol_options)


def plugin_modules(registry) -> list[str]:
    """Names of the modules registered as plugins in ``registry`` (to rebuild it elsewhere).

    Raises ``ValueError`` if a plugin is not an importable module (a plugin object
    registered in-process cannot be re-created in a worker).
    """
    names = []
    for name, plugin in registry.manager.list_name_plugin():
        if isinstance(plugin, types.ModuleType):
            names.append(plugin.__name__)
        else:
            raise ValueError(
                f"plugin {name!r} is a {type(plugin).__name__}, not a module; worker processes can only "
                "re-create plugins that are importable modules (use workers=1)"
            )
    return names


def rebuild_registry(modules: list[str]):
    """A registry with exactly these plugin modules (no entry points, no implicit built-ins)."""
    from ..plugins import build_registry

    return build_registry(autoload=False, builtins=False, plugins=[importlib.import_module(m) for m in modules])


def evaluate_chunked(
    simulator,
    hand,
    poses: torch.Tensor,
    mesh,
    *,
    protocol="lift",
    seed: int = 0,
    trials: int | None = None,
    chunk: int = DEFAULT_CHUNK,
    progress: Callable[[int], None] | None = None,
) -> list[GraspResult]:
    """``simulator.evaluate`` over ``chunk``-sized slices, calling ``progress(n)`` after each."""
    out: list[GraspResult] = []
    for s in range(0, poses.shape[0], chunk):
        part = simulator.evaluate(hand, poses[s : s + chunk], mesh, protocol=protocol, seed=seed, trials=trials)
        out.extend(part)
        if progress is not None:
            progress(len(part))
    return out


# ---------------------------------------------------------------------- worker side
_WORKER: dict = {}


def _worker_init(modules: list[str], job: EvaluationJob, vertices: np.ndarray, faces: np.ndarray, pieces=None) -> None:
    import trimesh

    from .object_geometry import PIECES_KEY

    torch.set_num_threads(1)  # one process per core
    registry = rebuild_registry(modules)
    _WORKER["hand"] = registry.load_hand(job.hand, **job.hand_options)
    _WORKER["simulator"] = registry.load_simulator(job.simulator, **job.simulator_options)
    _WORKER["mesh"] = trimesh.Trimesh(vertices=vertices, faces=faces, process=False)
    if pieces:
        _WORKER["mesh"].metadata[PIECES_KEY] = pieces
    _WORKER["job"] = job


def _worker_run(task: tuple[int, np.ndarray]) -> tuple[int, list[GraspResult]]:
    start, poses = task
    job: EvaluationJob = _WORKER["job"]
    hand = _WORKER["hand"]
    res = _WORKER["simulator"].evaluate(
        hand, torch.as_tensor(poses, dtype=hand.dtype), _WORKER["mesh"], protocol=job.protocol_arg(), seed=job.seed, trials=job.trials
    )
    return start, res


class EvaluationPool:
    """A spawn pool of ``workers`` processes set up once for one job and one object.

    >>> with EvaluationPool(registry, job, mesh, workers=2) as pool:   # doctest: +SKIP
    ...     results = pool.evaluate(poses)

    Creating the pool starts the processes; :meth:`warm_up` waits until every worker has
    loaded its hand and simulator (so timings can leave the start-up out).
    """

    def __init__(self, registry, job: EvaluationJob, mesh, *, workers: int = 2, chunk: int = DEFAULT_CHUNK):
        self.job = job
        self.chunk = max(1, int(chunk))
        self.workers = max(1, int(workers))
        ctx = mp.get_context("spawn")
        self._pool = ctx.Pool(
            processes=self.workers,
            initializer=_worker_init,
            initargs=(plugin_modules(registry), job, np.asarray(mesh.vertices), np.asarray(mesh.faces), given_pieces(mesh)),
        )

    def warm_up(self) -> None:
        """Block until every worker is initialised (each answers one empty task)."""
        self._pool.map(_worker_ping, range(self.workers), chunksize=1)

    def evaluate(self, poses: torch.Tensor, progress: Callable[[int], None] | None = None) -> list[GraspResult]:
        poses = torch.as_tensor(poses).detach().cpu()
        tasks = [(s, poses[s : s + self.chunk].numpy()) for s in range(0, poses.shape[0], self.chunk)]
        results: dict[int, list[GraspResult]] = {}
        for start, res in self._pool.imap_unordered(_worker_run, tasks):
            results[start] = res
            if progress is not None:
                progress(len(res))
        return [r for s in sorted(results) for r in results[s]]

    def close(self) -> None:
        self._pool.close()
        self._pool.join()

    def __enter__(self) -> "EvaluationPool":
        return self

    def __exit__(self, *exc) -> None:
        if exc[0] is None:
            self.close()
        else:
            self._pool.terminate()
            self._pool.join()


def _worker_ping(_i: int) -> bool:
    import time

    time.sleep(0.2)  # keep this worker busy so the other pings reach the other workers
    return "simulator" in _WORKER


def evaluate_parallel(
    registry,
    job: EvaluationJob,
    poses: torch.Tensor,
    mesh,
    *,
    workers: int = 1,
    chunk: int = DEFAULT_CHUNK,
    progress: Callable[[int], None] | None = None,
    hand=None,
    simulator=None,
) -> list[GraspResult]:
    """Evaluate (B, 9 + D) ``poses`` of ``job.hand`` on ``mesh`` with ``workers`` processes.

    ``workers <= 1`` (or a single chunk) runs in this process, through ``registry`` or the
    already loaded ``hand`` and ``simulator`` when given. Otherwise an
    :class:`EvaluationPool` of ``min(workers, chunks)`` processes.
    """
    poses = torch.as_tensor(poses).detach().cpu()
    B = poses.shape[0]
    if workers <= 1 or B <= chunk:
        hand = hand if hand is not None else registry.load_hand(job.hand, **job.hand_options)
        sim = simulator if simulator is not None else registry.load_simulator(job.simulator, **job.simulator_options)
        return evaluate_chunked(
            sim, hand, poses.to(hand.dtype), mesh, protocol=job.protocol_arg(), seed=job.seed, trials=job.trials, chunk=chunk, progress=progress
        )
    n_tasks = -(-B // chunk)
    with EvaluationPool(registry, job, mesh, workers=min(workers, n_tasks), chunk=chunk) as pool:
        return pool.evaluate(poses, progress)
