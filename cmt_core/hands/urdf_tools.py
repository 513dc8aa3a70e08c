"""URDF helpers shared by simulators and tests."""

from __future__ import annotations

import hashlib
import os
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path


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
    tmp = out.with_suffix(f".{os.getpid()}.tmp")  # per process: parallel workers write the same file
    tmp.write_bytes(ET.tostring(root, encoding="utf-8", xml_declaration=True))
    tmp.replace(out)
    return out
