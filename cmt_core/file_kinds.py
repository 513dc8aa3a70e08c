"""What kind of cmt file a path holds, told by its content rather than its name.

Errors about a file passed to the wrong option name what the file is and where it goes:
"out/mug.maps.npz is a maps file, not a grasp file; pass it to `cmt recover --maps`".
:func:`detect_kind` reads at most a file's first bytes (and a zip's member list), never
a whole mesh or model.

Kinds: ``grasp file`` (JSON with ``hand`` and ``grasps``, docs/grasp_file.md), ``maps file``
(``.npz`` with a ``contact`` array, docs/maps_file.md), ``point cloud`` (``.npy``,
``.xyz``, a ``.ply`` without faces, an ``.npz`` with ``points`` but no ``contact``),
``mesh`` (``.obj .stl .ply .off .glb .gltf``), ``checkpoint`` (a folder or file of a
transfer-model checkpoint), ``labels`` (a labelled mesh's part sidecar), ``evaluation``
(what ``cmt evaluate --out`` writes), ``folder``, ``missing`` and ``unknown``.
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

from .errors import CmtError

#: the files of a model checkpoint folder: its weights and its model config (named here, below
#: the model code, so that telling a checkpoint folder needs none of it)
CHECKPOINT_WEIGHTS = "model.safetensors"
CHECKPOINT_CONFIG = "config.json"

MESH_SUFFIXES = (".obj", ".stl", ".ply", ".off", ".glb", ".gltf")
CLOUD_SUFFIXES = (".npy", ".xyz")
#: the bytes read from a JSON file to tell its kind (grasp files hold their keys up front)
JSON_PEEK = 1 << 20

#: where each kind goes, for error messages
WHERE = {
    "grasp file": "pass it to `cmt transfer --template`, `cmt maps --grasps`, `cmt evaluate --grasps` or `cmt show`",
    "maps file": "pass it to `cmt recover --maps` or `cmt show`",
    "point cloud": "pass it as an object (--object)",
    "mesh": "pass it as an object (--object, --template-object)",
    "checkpoint": "pass it to --checkpoint",
    "labels": "it is the part-label sidecar of the mesh with the same stem; pass the mesh itself",
    "evaluation": "it is a result of `cmt evaluate`; pass the grasp file it names",
}


class FileKindError(CmtError):
    """A file of one kind was given where another kind is needed."""


def _ply_has_faces(path: Path) -> bool:
    with open(path, "rb") as fh:
        for _ in range(200):
            line = fh.readline()
            if not line or line.strip() == b"end_header":
                break
            parts = line.split()
            if len(parts) == 3 and parts[:2] == [b"element", b"face"]:
                return int(parts[2]) > 0
    return False


def _json_kind(path: Path) -> str:
    try:
        with open(path, "rb") as fh:
            raw = fh.read(JSON_PEEK + 1)
        doc = json.loads(raw.decode("utf-8")) if len(raw) <= JSON_PEEK else None
    except (OSError, UnicodeDecodeError, ValueError):
        return "unknown"
    if doc is None:  # a large JSON: look for the keys near the start
        head = raw[:4096].decode("utf-8", "ignore")
        if '"hand"' in head:
            return "grasp file"
        if '"cmt-labelled-mesh' in head:
            return "labels"
        return "unknown"
    if not isinstance(doc, dict):
        return "unknown"
    if "hand" in doc and "grasps" in doc:
        return "grasp file"
    if str(doc.get("format", "")).startswith("cmt-labelled-mesh") or "face_labels" in doc:
        return "labels"
    if "results" in doc and "summary" in doc:
        return "evaluation"
    if "model" in doc and ("step" in doc or "format" in doc):
        return "checkpoint"
    return "unknown"


def detect_kind(path: str | Path) -> str:
    """The kind of file ``path`` holds (see the module docstring)."""
    path = Path(path)
    if not path.exists():
        return "missing"
    if path.is_dir():
        if (path / CHECKPOINT_WEIGHTS).is_file() or (path / CHECKPOINT_CONFIG).is_file() or (path / "checkpoints").is_dir():
            return "checkpoint"
        return "folder"
    suffix = path.suffix.lower()
    try:
        with open(path, "rb") as fh:
            head = fh.read(8)
    except OSError:
        return "unknown"
    if head.startswith(b"PK"):
        if suffix in (".pt", ".pth", ".ckpt"):
            return "checkpoint"  # torch.save writes a zip
        try:
            with zipfile.ZipFile(path) as zf:
                names = {n.rsplit("/", 1)[-1] for n in zf.namelist()}
        except (zipfile.BadZipFile, OSError):
            return "unknown"
        if "contact.npy" in names:
            return "maps file"
        if "points.npy" in names:
            return "point cloud"
        if "data.pkl" in names:
            return "checkpoint"
        return "unknown"
    if suffix == ".safetensors" or suffix in (".pt", ".pth", ".ckpt"):
        return "checkpoint"
    if head.startswith(b"\x93NUMPY"):
        return "point cloud"
    if suffix == ".json" or head.lstrip()[:1] in (b"{", b"["):
        if suffix in (".gltf",):
            return "mesh"
        return _json_kind(path)
    if suffix == ".ply":
        try:
            return "mesh" if _ply_has_faces(path) else "point cloud"
        except (OSError, ValueError):
            return "unknown"
    if suffix in MESH_SUFFIXES:
        return "mesh"
    if suffix in CLOUD_SUFFIXES:
        return "point cloud"
    return "unknown"


def wrong_kind_message(path: str | Path, kind: str, wanted: str) -> str:
    """``PATH is a KIND, not a WANTED; where KIND goes`` (or why the file cannot be read)."""
    if kind == "missing":
        return f"{path} does not exist"
    if kind == "unknown":
        return f"{path} is not a {wanted} (nor any file cmt reads)"
    if kind == "folder":
        return f"{path} is a folder, not a {wanted}"
    where = WHERE.get(kind)
    return f"{path} is a {kind}, not a {wanted}" + (f"; {where}" if where else "")


def expect_kind(path: str | Path, wanted: str | tuple[str, ...], what: str | None = None) -> str:
    """The kind of ``path``; :class:`FileKindError` when it is none of ``wanted``.

    ``what``: the name of the wanted kind in the message (default: the first of ``wanted``).
    An ``unknown`` file passes (its own reader then says what is wrong with it).
    """
    wanted = (wanted,) if isinstance(wanted, str) else tuple(wanted)
    kind = detect_kind(path)
    if kind in wanted or kind == "unknown":
        return kind
    raise FileKindError(wrong_kind_message(path, kind, what or wanted[0]))
