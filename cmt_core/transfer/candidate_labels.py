"""Every candidate of a transfer with its simulated outcome: the data a selection rule is
fitted to (``scripts/fit_selection_model.py``) and measured against
(``benchmarks/selection_auc.py``)."""

from __future__ import annotations

from .config import SimCheck, TransferConfig
from .pipeline import TransferPipeline


def label_candidates(template, target_object, task: str, hand: str, *, num: int, trials: int = 3,
                     simulator: str | None = None, template_object=None, config=None, checkpoint=None) -> dict:
    """Every candidate of one transfer, simulated.

    Transfers ``template`` onto ``target_object`` as ``hand`` (``num`` grasps, ``config``'s
    K candidates each; default config: :class:`~cmt_core.transfer.TransferConfig`; default
    ``checkpoint``: the shipped model) with the simulation check on all K candidates,
    ``trials`` lift trials each, in ``simulator``. Returns numpy arrays, candidate-major
    within a grasp (``num · K`` rows): ``rates`` (held share), ``physics`` (the ``physics``
    rule's score), one array per :data:`~cmt_core.recovery.selection_model.FEATURE_NAMES`
    entry, ``poses`` (num · K, 9 + D; the template's frame) and ``k``."""
    from dataclasses import replace

    from ..recovery.score import selection_score
    from ..recovery.selection_model import FEATURE_NAMES

    base = config or TransferConfig()
    k = base.candidates_per_grasp
    config = replace(base, selection="sim", sim_check=SimCheck(candidates=k, trials=trials, simulator=simulator))
    result = TransferPipeline(checkpoint=checkpoint, config=config).run(template, target_object, task, hand=hand,
                                                 template_object=template_object, num=num)
    r = result.ranking
    energy = r.energy.reshape(-1)
    physics = selection_score(r.features, energy, rule="physics", max_penetration_mm=config.max_penetration_mm)
    table = {name: (energy if name == "energy" else getattr(r.features, name)).reshape(-1).double().numpy()
             for name in FEATURE_NAMES}
    return dict(rates=r.checked_rates.reshape(-1).numpy(), physics=physics.double().numpy(),
                poses=r.candidates.reshape(len(energy), -1).double().numpy(), k=k, **table)


__all__ = ["label_candidates"]
