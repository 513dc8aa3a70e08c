"""Reading the official MANO model file (``MANO_RIGHT.pkl``) without chumpy.

The official file is a Python-2 pickle of a dict. Some arrays in it (``shapedirs``) are
chumpy objects, and ``J_regressor`` is a scipy sparse matrix. :class:`ManoUnpickler`
maps every ``chumpy.*`` class to :class:`ChumpyStandIn`, which keeps the pickled state (a
plain ``Ch`` stores its value under ``'x'``), so chumpy need not be installed; numpy and
scipy.sparse classes load as the real thing (old module paths such as
``numpy.core.multiarray`` and ``scipy.sparse.csc`` are redirected). Any other class is
refused: the file is data, and a pickle could otherwise run arbitrary code.

Every problem raises :class:`~cmt_core.errors.DescriptionError` naming the file and the fix.
"""

from __future__ import annotations

import importlib
import pickle
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cmt_core.errors import DescriptionError

from .skeleton import MANO_PARENTS

NUM_VERTICES = 778
NUM_JOINTS = 16
NUM_POSE_FEATURES = 9 * (NUM_JOINTS - 1)  # 135: (R_i − I) of joints 1..15, row-major
ROOT_SENTINEL = 4294967295  # kintree_table's "no parent" (uint32 −1)

FIX = (
    "use the unmodified MANO_RIGHT.pkl from https://mano.is.tue.mpg.de (models/MANO_RIGHT.pkl "
    "of the download) and pass it as model_path=... or CMT_MANO_MODEL; or load 'mano' without "
    "a model file to get the built-in hand"
)


class ChumpyStandIn:
    """Placeholder for a pickled chumpy object: keeps its state, computes nothing."""

    stands_for = "chumpy"  #: the pickled chumpy class this stands in for

    def __new__(cls, *args, **kwargs):
        return object.__new__(cls)

    def __init__(self, *args, **kwargs):
        pass

    def __setstate__(self, state):
        if isinstance(state, tuple) and len(state) == 2:
            state = {**(state[0] or {}), **(state[1] or {})}
        object.__setattr__(self, "_state", state if isinstance(state, dict) else {"x": state})

    @property
    def value(self):
        """The stored array (``'x'``) or None for chumpy expressions without one."""
        state = getattr(self, "_state", {})
        x = state.get("x")
        while isinstance(x, ChumpyStandIn):
            x = x.value
        return x


_STAND_INS: dict[str, type] = {}

_BUILTIN_NAMES = {"object", "set", "frozenset", "slice", "complex", "bytearray", "list", "dict", "tuple", "int", "float", "bool", "str", "bytes"}
_NUMPY_NAMES = {"_reconstruct", "scalar", "ndarray", "dtype", "_frombuffer", "frombuffer"}


class ManoUnpickler(pickle.Unpickler):
    """An unpickler for MANO files: chumpy → :class:`ChumpyStandIn`; numpy/scipy only."""

    def find_class(self, module: str, name: str):
        if module == "chumpy" or module.startswith("chumpy."):
            key = f"{module}.{name}"
            if key not in _STAND_INS:
                _STAND_INS[key] = type(name, (ChumpyStandIn,), {"stands_for": key})
            return _STAND_INS[key]
        if (module == "scipy.sparse" or module.startswith("scipy.sparse.")) and name.endswith(("_matrix", "_array")):
            import scipy.sparse

            if hasattr(scipy.sparse, name):  # also maps old paths such as scipy.sparse.csc
                return getattr(scipy.sparse, name)
        elif (module == "numpy" or module.startswith("numpy.")) and (name in _NUMPY_NAMES or module == "numpy.dtypes"):
            if module.startswith("numpy.core"):
                try:  # numpy ≥ 2 moved numpy.core to numpy._core
                    mod = importlib.import_module("numpy._core" + module[len("numpy.core"):])
                    if hasattr(mod, name):
                        return getattr(mod, name)
                except ImportError:
                    pass
            return super().find_class(module, name)
        elif module in ("copy_reg", "copyreg") and name in ("_reconstructor", "__newobj__", "__newobj_ex__"):
            return super().find_class(module, name)
        elif module in ("__builtin__", "builtins") and name in _BUILTIN_NAMES:
            return super().find_class(module, name)
        elif module == "_codecs" and name == "encode":
            return super().find_class(module, name)
        elif module == "collections" and name == "OrderedDict":
            return super().find_class(module, name)
        raise pickle.UnpicklingError(f"refusing to load {module}.{name}: not part of a MANO model file")


@dataclass(frozen=True)
class ManoModelData:
    """The arrays of a MANO model file (float64 numpy, MANO's model frame, metres)."""

    path: Path
    v_template: np.ndarray  #: (778, 3)
    shapedirs: np.ndarray  #: (778, 3, S) shape blend shapes (S = 10 in the official file)
    posedirs: np.ndarray  #: (778, 3, 135) pose blend shapes
    J_regressor: np.ndarray  #: (16, 778) dense
    parents: tuple[int, ...]  #: (16,) from kintree_table, root = -1
    weights: np.ndarray  #: (778, 16) skinning weights
    faces: np.ndarray  #: (F, 3) int64
    hands_components: np.ndarray | None = None  #: (45, 45) PCA basis (rows)
    hands_mean: np.ndarray | None = None  #: (45,) mean pose


def _error(path: Path, what: str) -> DescriptionError:
    return DescriptionError(f"MANO model file {path}: {what}; {FIX}")


def _to_array(path: Path, key: str, value) -> np.ndarray:
    if isinstance(value, ChumpyStandIn):
        x = value.value
        if x is None:
            raise _error(path, f"{key!r} is a chumpy expression ({value.stands_for}) without a stored value, which cmt cannot evaluate")
        value = x
    try:
        import scipy.sparse

        if scipy.sparse.issparse(value):
            return _sparse_to_dense(path, key, value)
    except ImportError:  # pragma: no cover - scipy is a dependency
        pass
    try:
        arr = np.asarray(value)
    except Exception as exc:  # noqa: BLE001 - any failure means a malformed file
        raise _error(path, f"{key!r} is not an array ({type(value).__name__}: {exc})") from exc
    if arr.dtype == object:
        raise _error(path, f"{key!r} is not a numeric array (got {type(value).__name__})")
    return arr


def _sparse_to_dense(path: Path, key: str, value) -> np.ndarray:
    try:
        return np.asarray(value.toarray())
    except Exception:  # noqa: BLE001 - an old scipy pickle: rebuild from its raw fields
        import scipy.sparse

        d = vars(value)
        shape = d.get("_shape", d.get("shape"))
        fmt = getattr(value, "format", None) or d.get("format", "csc")
        try:
            cls = scipy.sparse.csr_matrix if fmt == "csr" else scipy.sparse.csc_matrix
            return cls((d["data"], d["indices"], d["indptr"]), shape=tuple(shape)).toarray()
        except Exception as exc:  # noqa: BLE001
            raise _error(path, f"{key!r} is a sparse matrix cmt cannot read ({exc})") from exc


def _check_shape(path: Path, key: str, arr: np.ndarray, shape: tuple) -> None:
    ok = arr.ndim == len(shape) and all(s is None or s == a for s, a in zip(shape, arr.shape))
    if not ok:
        want = "(" + ", ".join("*" if s is None else str(s) for s in shape) + ")"
        raise _error(path, f"{key!r} has shape {tuple(arr.shape)}, expected {want}")


def load_pickle(path: Path) -> dict:
    """Unpickle a MANO file with :class:`ManoUnpickler` (latin1, for Python-2 pickles)."""
    try:
        with open(path, "rb") as fh:
            data = ManoUnpickler(fh, encoding="latin1").load()
    except FileNotFoundError as exc:
        raise DescriptionError(f"MANO model file {path} does not exist; {FIX}") from exc
    except IsADirectoryError as exc:
        raise DescriptionError(f"MANO model file {path} is a directory; point at MANO_RIGHT.pkl inside it") from exc
    except PermissionError as exc:
        raise DescriptionError(f"MANO model file {path} cannot be read ({exc}); fix its permissions") from exc
    except Exception as exc:  # noqa: BLE001 - UnpicklingError, EOFError, ValueError, ...
        raise _error(path, f"is not a readable MANO pickle ({type(exc).__name__}: {exc})") from exc
    if not isinstance(data, dict):
        raise _error(path, f"holds a {type(data).__name__}, not the dict of a MANO model")
    return data


def read_mano_file(path: str | Path) -> ManoModelData:
    """Load and validate a MANO model file; every problem raises DescriptionError."""
    path = Path(path).expanduser()
    raw = load_pickle(path)
    required = ("v_template", "shapedirs", "posedirs", "J_regressor", "kintree_table", "weights", "f")
    missing = [k for k in required if k not in raw]
    if missing:
        raise _error(path, f"lacks the key(s) {missing} (it has {sorted(map(str, raw))})")
    arr = {k: _to_array(path, k, raw[k]) for k in required}
    _check_shape(path, "v_template", arr["v_template"], (NUM_VERTICES, 3))
    _check_shape(path, "shapedirs", arr["shapedirs"], (NUM_VERTICES, 3, None))
    _check_shape(path, "posedirs", arr["posedirs"], (NUM_VERTICES, 3, NUM_POSE_FEATURES))
    _check_shape(path, "J_regressor", arr["J_regressor"], (NUM_JOINTS, NUM_VERTICES))
    _check_shape(path, "kintree_table", arr["kintree_table"], (2, NUM_JOINTS))
    _check_shape(path, "weights", arr["weights"], (NUM_VERTICES, NUM_JOINTS))
    _check_shape(path, "f", arr["f"], (None, 3))

    kin = arr["kintree_table"].astype(np.int64)
    parents = tuple(-1 if (p == ROOT_SENTINEL or p < 0) else int(p) for p in kin[0])
    if tuple(int(i) for i in kin[1]) != tuple(range(NUM_JOINTS)) or parents != MANO_PARENTS:
        raise _error(path, f"kintree_table {kin.tolist()} is not MANO's 16-joint hand tree (parents {list(MANO_PARENTS)})")
    faces = arr["f"].astype(np.int64)
    if faces.size == 0 or faces.min() < 0 or faces.max() >= NUM_VERTICES:
        raise _error(path, f"faces 'f' index vertices outside [0, {NUM_VERTICES})")

    floats = {}
    for k in ("v_template", "shapedirs", "posedirs", "J_regressor", "weights"):
        a = arr[k].astype(np.float64)
        if not np.all(np.isfinite(a)):
            raise _error(path, f"{k!r} contains NaN or infinite values")
        floats[k] = a
    w = floats["weights"]
    if np.any(w < -1e-6) or np.any(np.abs(w.sum(1) - 1) > 1e-3):
        raise _error(path, "skinning 'weights' are not non-negative rows summing to 1")

    comps = mean = None
    if "hands_components" in raw:
        comps = _to_array(path, "hands_components", raw["hands_components"]).astype(np.float64)
        _check_shape(path, "hands_components", comps, (None, 45))
        mean = np.zeros(45)
        if "hands_mean" in raw:
            mean = _to_array(path, "hands_mean", raw["hands_mean"]).astype(np.float64).reshape(-1)
            _check_shape(path, "hands_mean", mean, (45,))
    return ManoModelData(
        path=path,
        v_template=floats["v_template"],
        shapedirs=floats["shapedirs"],
        posedirs=floats["posedirs"],
        J_regressor=floats["J_regressor"],
        parents=parents,
        weights=w,
        faces=faces,
        hands_components=comps,
        hands_mean=mean,
    )
