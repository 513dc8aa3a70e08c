"""The MANO hand plugin: registers the hand ``mano`` (right hand, MANO's parameterisation).

Pose: cmt's ``(B, 9 + 45)`` layout — root translation (the wrist joint's position), 6D
root rotation, then the 45 axis-angle components of MANO joints 1..15 in MANO's order
(``index1_x … thumb3_z``; see :mod:`.skeleton` for axes, limits and naming). Two backends,
chosen when the hand is loaded, and reported by ``hand.backend`` and a log line:

- ``"mano-official"``: the user's own official model file, from ``model_path=...`` or the
  environment variable ``CMT_MANO_MODEL`` (or ``MANO_MODEL_PATH``): a ``MANO_RIGHT.pkl``
  or a folder holding one. Read without chumpy (:mod:`.model_file`); linear blend skinning
  with shape and pose blend shapes (:mod:`.official`). The file is licensed by the MANO
  authors (https://mano.is.tue.mpg.de) and is never shipped with cmt.
- ``"mano-builtin"``: an articulated capsule hand with MANO's joint tree and human
  proportions (:mod:`.builtin`), used when no model file is given; it can export a URDF
  for simulators.

Options of ``registry.load_hand("mano", ...)``: ``model_path``, ``betas`` (shape, ≤ 10
values; their meaning differs per backend), ``surface_points``, ``backend`` ("auto",
"official" or "builtin").
"""

from __future__ import annotations

import logging
import os
from pathlib import Path
from typing import Literal, Sequence

from cmt_core.errors import DescriptionError
from cmt_core.plugins import hookimpl
from cmt_core.specs import HandSpec

logger = logging.getLogger("cmt.hands.mano")
_BUILTIN_NOTICE_SHOWN = False

#: environment variables naming the official model file (first set one wins)
MODEL_ENV_VARS: tuple[str, ...] = ("CMT_MANO_MODEL", "MANO_MODEL_PATH")
#: where a folder may hold the right-hand model (the official download, smplx layouts)
_CANDIDATES = ("MANO_RIGHT.pkl", "mano/MANO_RIGHT.pkl", "models/MANO_RIGHT.pkl", "mano_v1_2/models/MANO_RIGHT.pkl")


def resolve_model_path(model_path: str | os.PathLike | None = None) -> Path | None:
    """The official model file to use, or None when none is configured.

    ``model_path`` wins over the environment. A path that is given but does not lead to a
    file raises :class:`~cmt_core.errors.DescriptionError` (no silent fallback).
    """
    source = "model_path"
    if model_path is None:
        for var in MODEL_ENV_VARS:
            value = os.environ.get(var, "").strip()
            if value:
                model_path, source = value, f"${var}"
                break
    if model_path is None:
        return None
    path = Path(model_path).expanduser()
    if path.is_dir():
        for cand in _CANDIDATES:
            if (path / cand).is_file():
                return path / cand
        raise DescriptionError(
            f"{source} = {path} is a folder without MANO_RIGHT.pkl (looked for {', '.join(_CANDIDATES)}); "
            "point it at the file itself"
        )
    if not path.is_file():
        raise DescriptionError(
            f"{source} = {path} does not exist; download MANO_RIGHT.pkl from https://mano.is.tue.mpg.de "
            "and point at it, or unset it to use the built-in hand"
        )
    return path


def _load(
    device: str = "cpu",
    model_path: str | os.PathLike | None = None,
    betas: Sequence[float] | None = None,
    surface_points: int | None = None,
    backend: Literal["auto", "official", "builtin"] = "auto",
):
    """Build the ``mano`` hand: the official model when a file is configured, else built-in."""
    if backend not in ("auto", "official", "builtin"):
        raise ValueError(f"mano: backend must be 'auto', 'official' or 'builtin', got {backend!r}")
    path = None if backend == "builtin" else resolve_model_path(model_path)
    if path is None and backend == "official":
        raise DescriptionError(
            "mano: backend='official' needs the official model file: pass model_path=... or set "
            f"{' or '.join(MODEL_ENV_VARS)} to your MANO_RIGHT.pkl (https://mano.is.tue.mpg.de)"
        )
    if path is not None:
        from .official import ManoOfficialHand

        hand = ManoOfficialHand(path, betas=betas, device=device, surface_points=surface_points)
        logger.info("mano: backend mano-official, model file %s", path)
        return hand
    from .builtin import ManoBuiltinHand

    hand = ManoBuiltinHand(betas=betas, device=device, surface_points=surface_points)
    global _BUILTIN_NOTICE_SHOWN
    # once per process: a command that loads the hand several times says it once
    logger.log(
        logging.INFO if _BUILTIN_NOTICE_SHOWN else logging.WARNING,
        "mano: backend mano-builtin (an articulated approximation of the MANO hand); "
        "pass model_path=... or set %s to use the official MANO_RIGHT.pkl", MODEL_ENV_VARS[0],
    )
    _BUILTIN_NOTICE_SHOWN = True
    return hand


@hookimpl
def cmt_register_hands(register):
    register(
        HandSpec(
            name="mano",
            loader=_load,
            summary="MANO right hand (16 joints, 45 axis-angle DoF): official model file if configured "
            "(model_path / $CMT_MANO_MODEL), else a built-in articulated hand",
            backend="mano-official|mano-builtin",
        )
    )
