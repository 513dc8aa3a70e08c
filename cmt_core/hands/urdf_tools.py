"""URDF helpers shared by simulators and tests."""

from __future__ import annotations

import hashlib
import math
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from ..io import atomic_write_bytes


def rpy_matrix(rpy) -> np.ndarray:
    """(3, 3) rotation of a URDF ``rpy`` triple (radians): Rz(yaw) @ Ry(pitch) @ Rx(roll)."""
    r, p, y = (float(v) for v in rpy)
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def collision_only_urdf(path: str | Path, out_dir: str | Path | None = None) -> Path:
    """A copy of the URDF without ``<visual>`` elements, mesh paths made absolute.

    SAPIEN builds render bodies for visuals, which needs a rendering device; cmt runs
    physics with no render system, so simulators load this copy. Cached by content hash.
    """
    path = Path(path).resolve()
    text = path.read_bytes()
    digest = hashlib.sha1(text).hexdigest()[:16]
    out_dir = Path(out_dir or Path(tempfile.gettempdir()) / "cmt_urdf")
    out_dir.mkdir(parents=True, exist_ok=True)
    out = out_dir / f"{path.stem}-{digest}.urdf"
    if out.exists():
        return out
    root = ET.fromstring(text)
    for link in root.findall("link"):
        for vis in link.findall("visual"):
            link.remove(vis)
        for mesh in link.iter("mesh"):
            fn = mesh.get("filename", "")
            if fn and not fn.startswith(("package://", "/")):
                mesh.set("filename", str((path.parent / fn).resolve()))
    # atomic with a unique temporary name: parallel workers may write the same file
    return atomic_write_bytes(out, ET.tostring(root, encoding="utf-8", xml_declaration=True))


def build_chain(urdf_bytes: bytes, source: str = "<urdf>"):
    """pytorch-kinematics' chain of a URDF, without its parser's per-element messages.

    The parser reports every tag and attribute it does not read ('Unknown attribute "name"
    in .../visual', one line each; hundreds for some third-party URDFs) straight to stderr.
    None of them touch the kinematics, so they are collected and logged once, at debug level,
    on the ``cmt.hands`` logger.
    """
    import logging

    import pytorch_kinematics as pk
    from pytorch_kinematics.urdf_parser_py.xml_reflection import core

    skipped: list[str] = []
    previous = core.on_error
    core.on_error = skipped.append
    try:
        chain = pk.build_chain_from_urdf(urdf_bytes)
    finally:
        core.on_error = previous
    if skipped:
        logging.getLogger("cmt.hands").debug(
            "%s: the kinematics parser skipped %d elements it does not read (first: %s)", source, len(skipped), skipped[0])
    return chain
