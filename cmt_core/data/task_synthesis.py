"""Task-aware synthesis: a labelled object + a task (or a list of parts) → grasps.

The task picks the object parts the hand may touch and the side it comes from; those become
a :class:`~cmt_core.synthesis.region.TaskRegion`, and :class:`GraspSynthesis` optimises
grasps against it. ``cmt synthesize`` and the shipped demo templates both call
:func:`synthesize_for_task`.

>>> from cmt_core.data.user_meshes import load_user_object          # doctest: +SKIP
>>> mug = load_user_object("mug.ply")                                # doctest: +SKIP
>>> grasps = synthesize_for_task(hand, mug, "hold the mug by its handle", num=4)  # doctest: +SKIP
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Sequence

from ..errors import MeshError
from ..synthesis.config import SynthesisConfig
from ..synthesis.errors import SynthesisError
from ..synthesis.region import TaskRegion
from ..synthesis.synthesize import GraspSynthesis

if TYPE_CHECKING:  # pragma: no cover
    from .tasks import Task
    from .user_meshes import UserObject
    from ..grasp_file import GraspSet
    from ..hands.model import HandModel
    from ..objects.cloud import ObjectCloud


@dataclass(frozen=True)
class TaskChoice:
    """What a task asks of the hand on one object."""

    task: "Task | None"  #: the resolved task, or None (explicit parts, or task-free)
    parts: tuple[str, ...] | None  #: object parts the hand may touch; None: anywhere
    approach: str | None  #: side the hand comes from ("+x" ... "-z"); None: any


def find_object_task(target: "UserObject", text: str) -> "Task":
    """The task called ``text`` among the object's tasks (label sidecar, else its category's).

    ``text`` may be the task's name, key or one of its texts (case-insensitive).
    """
    from .tasks import UnknownTaskError, find_task

    for t in target.tasks:
        if text.strip().lower() in (t.name.lower(), t.key.lower(), *(x.strip().lower() for x in t.texts)):
            return t
    try:
        return find_task(text, target.category)
    except KeyError as exc:  # UnknownTaskError / UnknownCategoryError
        if isinstance(exc, UnknownTaskError):
            raise
        raise UnknownTaskError(
            f"no task {text!r} for category {target.category!r} (not a built-in category, and the label sidecar "
            f"defines {[t.name for t in target.tasks] or 'no tasks'}); use --parts, or --category with a known category"
        ) from exc


def resolve_task(
    target: "UserObject",
    task: "str | Task | None" = None,
    *,
    parts: Sequence[str] | None = None,
    approach: str | None = None,
) -> TaskChoice:
    """Check a task (text or :class:`~cmt_core.data.tasks.Task`) or explicit ``parts`` against
    the object's part labels; a task and parts exclude each other.

    ``approach`` overrides the task's own. Raises :class:`MeshError` when the object has no
    part labels, :class:`SynthesisError` when it lacks a part the task or ``parts`` name.
    """
    if task is not None and parts is not None:
        raise SynthesisError("give a task or a list of parts, not both (a task names its own parts)")
    if task is None and parts is None:
        return TaskChoice(None, None, approach)
    if not target.labelled:
        raise MeshError(
            f"{target.path} has no part labels, so a task or --parts cannot be used; add a label sidecar "
            f"({target.path.with_suffix('.json').name}, see `cmt data build --help`) or drop --task/--parts "
            "for task-free grasps"
        )
    present = {target.part_names[i] for i in set(target.face_labels.tolist())}
    if task is not None:
        if isinstance(task, str):
            task = find_object_task(target, task)
        if not task.applies_to(present):
            raise SynthesisError(
                f"task {task.key!r} touches parts {list(task.parts)} but {target.path.name} has only "
                f"{sorted(present)}; choose a task whose parts the object has"
            )
        return TaskChoice(task, tuple(task.parts), approach or task.approach)
    missing = [q for q in parts if q not in present]
    if missing:
        raise SynthesisError(f"{target.path.name} has no part(s) {missing}; its parts are {sorted(present)}")
    return TaskChoice(None, tuple(parts), approach)


def synthesize_for_task(
    hand: "HandModel",
    target: "UserObject",
    task: "str | Task | None" = None,
    *,
    num: int = 8,
    parts: Sequence[str] | None = None,
    approach: str | None = None,
    config: SynthesisConfig | None = None,
    simulator=None,
    cloud: "ObjectCloud | None" = None,
    points: int = 2048,
    seed: int = 0,
    object_mesh: str | None = None,
) -> "GraspSet":
    """Analytical grasps of ``hand`` on ``target`` for ``task`` (or ``parts``), best first.

    target: the object (mesh path, scale, part labels, tasks), see
        :func:`cmt_core.data.user_meshes.load_user_object`.
    task / parts / approach: see :func:`resolve_task`; all None gives task-free grasps.
    simulator: a loaded simulator that must accept each grasp, or None (geometric filters alone).
    cloud: the object's surface samples; default ``points`` samples of the mesh (seed 0).
    object_mesh: the mesh reference written in the grasp set (default: the mesh path).

    Returns a :class:`~cmt_core.grasp_file.GraspSet` of at most ``num`` accepted grasps (possibly
    none) with ``extra["synthesis"]`` (attempts, yield, rejections) and, for a task or parts,
    ``extra["task_parts"]``.
    """
    from ..objects.cloud import ObjectCloud

    if num < 1:
        raise SynthesisError(f"num must be at least 1, got {num}")
    if cloud is None:
        cloud = ObjectCloud.from_mesh(target.load_mesh(), points, seed=0, source=str(target.path))
    choice = resolve_task(target, task, parts=parts, approach=approach)
    cfg = config if config is not None else SynthesisConfig()
    region = None
    if choice.parts is not None or choice.approach is not None:
        parts_list = None if choice.parts is None else list(choice.parts)
        region = TaskRegion.from_labelled_mesh(target.labelled_mesh(), parts_list, approach=choice.approach,
                                               n=cfg.region_points, seed=0)
    result = GraspSynthesis(hand, cloud, region, cfg, simulator=simulator).run(num, seed=seed)
    gs = result.to_grasp_set(hand, object_mesh=str(target.path) if object_mesh is None else object_mesh,
                             task=None if choice.task is None else choice.task.text)
    gs.object_scale = target.scale
    if choice.parts is not None:
        gs.extra["task_parts"] = list(choice.parts)
    return gs
