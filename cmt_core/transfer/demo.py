"""``cmt demo``: the whole method on a fresh install, offline, in under a minute.

A generated template mug (category ``mug``, instance 0) with a synthesised template grasp
"hold the mug by its handle", a novel generated mug (instance 7, never seen in training: the
training set uses instances 0-3), the shipped model, grasps for the chosen hand, simulated,
with a printed summary and pictures.

The template grasps ship in ``cmt_core/assets/templates/`` (one grasp file per built-in
hand, made by the analytical synthesiser on mug instance 0 and accepted by the simulator);
``python -m cmt_core.transfer.assets --from-dataset DIR`` copies them from a dataset built
by ``cmt data build``. A hand without a shipped template (a plugin's) is driven by the
ShadowHand template: the maps are hand-agnostic, so this is a cross-embodiment transfer.
"""

from __future__ import annotations

from contextlib import ExitStack, contextmanager
from dataclasses import dataclass
from pathlib import Path

from ..errors import CmtError
from .assets import TEMPLATES_DIR, template_grasp_file

DEMO_CATEGORY = "mug"
DEMO_TASK = "hold the mug by its handle"
TEMPLATE_SEED = 0
TARGET_SEED = 7
FALLBACK_TEMPLATE_HAND = "shadowhand"


@dataclass
class DemoRun:
    result: object  #: the :class:`~cmt_core.transfer.TransferResult`
    out: Path
    files: dict


def demo_objects(out: Path, written: list[Path] | None = None) -> tuple[Path, Path]:
    """Write the template mug and the novel mug (labelled meshes) under ``out``; the files
    this call creates are appended to ``written``."""
    from ..data.categories import generate

    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for seed, name in ((TEMPLATE_SEED, "template_mug"), (TARGET_SEED, "novel_mug")):
        path = out / f"{name}.ply"
        if not path.is_file():
            before = set(out.iterdir())
            generate(DEMO_CATEGORY, seed=seed).save(path)
            if written is not None:
                written.extend(sorted(set(out.iterdir()) - before))
        paths.append(path)
    return paths[0], paths[1]


@contextmanager
def _inputs_removed_on_failure(out: Path):
    """Yield a list for the input files the demo writes; when the block fails (an error,
    Ctrl-C, or a hard exit after one), they are removed again, and ``out`` too when this run
    created it and nothing else is in it."""
    from ..io import in_flight

    created = not out.exists()
    written: list[Path] = []
    with ExitStack() as stack:
        if created:
            stack.enter_context(in_flight(out, folder=True))
        try:
            yield written, stack
        except BaseException:
            for f in written:
                f.unlink(missing_ok=True)
            if created and out.is_dir() and not any(out.iterdir()):
                out.rmdir()
            raise


def run_demo(
    hand: str = "shadowhand",
    out: str | Path = "cmt_demo",
    *,
    num: int = 8,
    simulate: bool = True,
    simulator: str | None = None,
    pictures: bool = True,
    checkpoint: str | Path | None = None,
    device: str = "cpu",
    seed: int = 0,
    progress: bool = True,
    config=None,
) -> DemoRun:
    """Run the demo for ``hand``; writes objects, grasps, maps and pictures under ``out``.

    ``config``: a :class:`~cmt_core.transfer.TransferConfig` replacing the default one
    (``num`` and ``seed`` still apply).
    """
    from ..plugins import build_registry
    from .config import TransferConfig
    from .pipeline import TransferPipeline

    out = Path(out)
    registry = build_registry()
    registry.hand_spec(hand)  # an unknown hand fails here, listing the registered ones, before any file is written
    template_hand = hand if template_grasp_file(hand) is not None else FALLBACK_TEMPLATE_HAND
    grasps = template_grasp_file(template_hand)
    if grasps is None:
        raise CmtError(
            f"no demo template grasp ships in {TEMPLATES_DIR} (an incomplete install?); regenerate them with "
            "`python -m cmt_core.transfer.assets --build`"
        )
    if simulate:
        registry.choose_simulator(simulator)  # an unknown or unavailable simulator fails before any file
    from dataclasses import replace

    from ..io import in_flight

    config = replace(config or TransferConfig(), seed=seed)
    pipe = TransferPipeline(checkpoint=checkpoint, registry=registry, device=device, config=config)
    with _inputs_removed_on_failure(out) as (written, stack):
        template_mesh, target_mesh = demo_objects(out, written)
        for f in written:
            stack.enter_context(in_flight(f))
        result = pipe.run(
            grasps, target_mesh, DEMO_TASK, hand=hand, template_object=template_mesh, num=num,
            simulate=simulate, simulator=simulator, progress=progress,
        )
        grasp_path, maps_path = result.save(out / f"novel_mug_{hand}.json")
    files = {"grasps": str(grasp_path), "maps": str(maps_path), "template": str(grasps),
             "template_object": str(template_mesh), "target_object": str(target_mesh), "pictures": []}
    if pictures:
        from ..viz import render_transfer_result, transfer_pictures_dir

        files["pictures"] = [str(p) for p in render_transfer_result(result, transfer_pictures_dir(grasp_path))]
    return DemoRun(result=result, out=out, files=files)
