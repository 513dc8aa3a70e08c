"""The result of a transfer: grasps of the target hand with the maps they came from, their
metrics and timings; its summary, table row and files.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from torch import Tensor

from ..grasp_file import GraspSet, save_grasp_file
from ..intervals import wilson_interval
from ..maps import ObjectMaps
from ..objects.cloud import ObjectCloud
from .task_match import TaskMatch


@dataclass
class TransferResult:
    """Grasps of ``hand`` on the target, with the maps they came from and the timings."""

    hand: Any  #: the target :class:`~cmt_core.hands.model.HandModel`
    poses: Tensor  #: (B, 9 + D) recovered grasps, target object frame
    metrics: list[dict]  #: B dicts: contact_error, contact_mass, penetration_mm, coverage, contact_parts, ok, ...
    target: ObjectCloud  #: the target's N points and normals (and mesh, when it has one)
    target_maps: ObjectMaps  #: sampled target maps (B, N ...), target frame, CPU
    template_cloud: ObjectCloud  #: the template object's N points and normals
    template_grasp_maps: ObjectMaps  #: the template grasps' maps (K, N ...), CPU
    task: str
    task_match: TaskMatch | None
    template_hand: str
    template_indices: np.ndarray  #: (B,) template grasp each sample was conditioned on
    timings: dict[str, float] = field(default_factory=dict)  #: seconds per stage
    simulation: list | None = None  #: :class:`~cmt_core.sim.result.GraspResult` per grasp
    simulator: str | None = None
    settings: dict = field(default_factory=dict)
    #: the target's alignment to the template frame (:meth:`Alignment.to_dict`), or None
    alignment: dict | None = None
    #: every recovered candidate, scored (:class:`~cmt_core.transfer.selection.Ranking`;
    #: template frame), with the simulation check's held shares when one ran
    ranking: Any = None

    @property
    def num(self) -> int:
        return int(self.poses.shape[0])

    @property
    def maps(self) -> dict[str, np.ndarray]:
        """NumPy arrays of the sampled target maps: contact (B, N), part (B, N), direction (B, N, 3)."""
        return self.target_maps.arrays()

    @property
    def template_maps(self) -> dict[str, np.ndarray]:
        """NumPy arrays of the template's points (N, 3), normals (N, 3) and maps (K, N ...)."""
        cloud = self.template_cloud
        return {"points": cloud.points.cpu().numpy(), "normals": cloud.normals.cpu().numpy(),
                **self.template_grasp_maps.arrays()}

    def seconds_per_grasp(self, include_simulation: bool = False) -> float:
        total = sum(v for k, v in self.timings.items() if include_simulation or k != "simulation")
        return total / max(1, self.num)

    def summary(self) -> dict:
        """Means over the grasps, and the timings; what ``cmt transfer --json`` prints."""
        m = self.metrics

        def mean(key):
            vals = [r[key] for r in m if r.get(key) is not None and math.isfinite(r[key])]
            return float(np.mean(vals)) if vals else None

        out = {
            "hand": self.hand.name,
            "template_hand": self.template_hand,
            "task": self.task,
            "task_known": None if self.task_match is None else self.task_match.known,
            "grasps": self.num,
            "contact_error": mean("contact_error"),
            "contact_mass": mean("contact_mass"),
            "contact_parts": mean("contact_parts"),
            "penetration_mm": mean("penetration_mm"),
            "coverage": mean("coverage"),
            "reliable_fraction": mean("reliable_fraction"),
            "ok": int(sum(bool(r.get("ok")) for r in m)),
            "timings_s": {k: round(v, 4) for k, v in self.timings.items()},
            "seconds_per_grasp": round(self.seconds_per_grasp(), 4),
            "alignment": self.alignment,
        }
        if self.simulation is not None:
            from ..sim.result import summarize

            out["simulator"] = self.simulator
            out["simulation"] = summarize(self.simulation)
        return out

    def grasp_set(self, object_mesh: str | None = None, object_scale: float = 1.0) -> GraspSet:
        gs = GraspSet.from_poses(
            self.hand, self.poses, object_mesh=object_mesh, object_scale=object_scale, task=self.task, metrics=self.metrics
        )
        gs.extra["transfer"] = {
            "template_hand": self.template_hand,
            "task_match": None if self.task_match is None else self.task_match.to_dict(),
            "timings_s": {k: round(v, 4) for k, v in self.timings.items()},
            **self.settings,
        }
        if self.simulator is not None:
            gs.extra["transfer"]["simulator"] = self.simulator
        return gs

    def maps_path(self, grasp_path: str | Path) -> Path:
        p = Path(grasp_path)
        return p.with_name(p.stem + ".maps.npz")

    def save(self, path: str | Path) -> tuple[Path, Path]:
        """Write the grasp file ``path`` (docs/grasp_file.md) and the target maps next to it
        (``<stem>.maps.npz``: points, normals, contact, part, direction, template_*).
        Both atomically. Returns (grasp file, maps file)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        maps_path = self.maps_path(path)
        self.target_maps.save(maps_path, points=self.target.points.cpu().numpy(),
                              normals=self.target.normals.cpu().numpy(),
                              **{f"template_{k}": v for k, v in self.template_maps.items()},
                              template_indices=self.template_indices)
        gs = self.grasp_set()
        if self.target.source is not None:
            gs.set_object(self.target.source, path, scale=self.target.scale)
        gs.extra["transfer"]["maps"] = maps_path.name
        save_grasp_file(gs, path)
        return path, maps_path


def summary_row(summary: dict) -> dict[str, str | int]:
    """One table row (display strings) of a :meth:`TransferResult.summary`.

    Columns: SR, its 95 % Wilson interval over the simulated grasps (16 grasps leave
    about ±0.2) and simulator first when the grasps were simulated (last, reading "-", when
    not), then hand, from, grasps, ok, contact err, map mass (the sampled map's mean
    contact, beside the error it is compared with), pen mm, coverage, s/grasp.
    """

    def fmt(x, spec: str = ".3f") -> str:
        return "-" if x is None or not math.isfinite(x) else format(x, spec)

    sim = summary.get("simulation")
    interval = "-"
    if sim is not None and sim.get("success") is not None and math.isfinite(sim["success"]):
        n = int(sim.get("grasps") or summary["grasps"])
        lo, hi = wilson_interval(round(float(sim["success"]) * n), n)
        interval = f"[{lo:.2f}, {hi:.2f}]"
    sim_cols = {
        "SR": "-" if sim is None else fmt(sim.get("success"), ".2f"),
        "95% CI": interval,
        "simulator": "-" if sim is None else summary["simulator"],
    }
    row = {
        "hand": summary["hand"],
        "from": summary["template_hand"],
        "grasps": summary["grasps"],
        "ok": summary["ok"],
        "contact err": fmt(summary["contact_error"]),
        "map mass": fmt(summary.get("contact_mass")),
        "pen mm": fmt(summary["penetration_mm"], ".2f"),
        "coverage": fmt(summary["coverage"]),
        "s/grasp": fmt(summary["seconds_per_grasp"], ".2f"),
    }
    return {**sim_cols, **row} if sim is not None else {**row, **sim_cols}
