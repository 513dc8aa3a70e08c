"""What one transfer is asked to do: :class:`TransferRequest`, the argument of
:meth:`~cmt_core.transfer.TransferPipeline.run`."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..grasp_file import GraspSet, load_grasp_file
from .stages import TransferError

#: grasps a transfer returns when its request gives no ``num``
DEFAULT_NUM = 8


@dataclass(frozen=True)
class TransferRequest:
    """Template grasps (a grasp file of any registered hand, or a :class:`GraspSet`) onto
    ``target_object`` (mesh or point cloud path, trimesh, (M, 3) array or ObjectCloud) for
    ``task``, as ``num`` grasps of ``hand``.

    ``hand``: default the template's hand. ``template_object``: default the mesh the grasp
    file names (then at the file's scale unless ``template_scale`` is given). ``num``: the
    grasps returned (default :data:`DEFAULT_NUM`; see :meth:`check`). ``align``: the
    target's frame alignment (default the config's): "auto", "none", a (4, 4) rigid transform
    from the target's frame to the template's, or a file holding one. ``simulate``: also run ``simulator`` (default: the
    best available) with ``protocol``, ``trials`` and ``workers``.
    """

    template_grasps: str | Path | GraspSet
    target_object: Any
    task: str
    hand: str | None = None
    template_object: Any = None
    num: int | None = None
    target_scale: float = 1.0
    template_scale: float | None = None
    align: Any = None
    simulate: bool = False
    simulator: str | None = None
    protocol: str = "lift"
    trials: int | None = None
    workers: int = 1
    progress: bool = False

    def check(self, config_num: int | None = None) -> int:
        """The number of grasps to produce: the request's ``num``; when it gives none, the
        deprecated ``TransferConfig.num`` (``config_num``), else :data:`DEFAULT_NUM`.
        Refuses an empty task or a count below one."""
        num = self.num if self.num is not None else config_num
        num = DEFAULT_NUM if num is None else int(num)
        if num < 1:
            raise TransferError(f"num must be at least 1, got {num}")
        if not isinstance(self.task, str) or not self.task.strip():
            raise TransferError("the task text is empty; describe the task, e.g. 'hold the mug by its handle'")
        return num

    def grasp_set(self) -> GraspSet:
        g = self.template_grasps
        return g if isinstance(g, GraspSet) else load_grasp_file(g)

    def template_source(self, grasps: GraspSet) -> tuple[Any, float]:
        """(template object, its scale): as given, else the mesh the grasp file names."""
        obj, scale = self.template_object, self.template_scale
        if obj is None:
            obj = grasps.object_path()
            if obj is None:
                raise TransferError(
                    f"{grasps.path or 'the template grasp file'} names no object mesh; pass the template object"
                )
            if scale is None:
                scale = grasps.object_scale
        return obj, float(scale or 1.0)
