"""Reading pickled ``.npy`` files without running their code.

DexGraspNet and DexGraspBench store their grasps as ``.npy`` files that hold pickled Python
objects (``np.save`` of a list or a dict: an object array). ``np.load(allow_pickle=True)``
on such a file runs whatever the pickle names, so a file from elsewhere could run any
code. :func:`load_npy` reads them with a restricted unpickler instead:

- plain containers and values are built by the unpickler itself (dict, list, tuple, str,
  bytes, int, float, bool, None); they name no code;
- the only names a pickle may look up are the four numpy uses to rebuild arrays and
  scalars (``_reconstruct``, ``ndarray``, ``dtype``, ``scalar``, from ``numpy.core`` or
  ``numpy._core``), and each is replaced by a checking stand-in: arrays only of class
  ``ndarray``, dtypes only of booleans, integers, floats, complex numbers, strings or
  Python objects (no structured, void or datetime types), scalars only of numeric dtypes;
- any other name (``os.system``, ``builtins.eval``, a class of any module) stops the load
  with :class:`UnsafePickleError` before anything is called.

A file that is not pickled (a plain numeric array) is read with ``allow_pickle=False``.
"""

from __future__ import annotations

import io
import pickle
from pathlib import Path

import numpy as np

from ..errors import CmtError


class UnsafePickleError(CmtError):
    """A pickled file names something other than numpy's array rebuilding."""


#: dtype kinds the stand-in accepts: bool, signed, unsigned, float, complex, str, bytes, object
_SAFE_KINDS = set("biufcUSO")
_NUMPY_MODULES = ("numpy.core.multiarray", "numpy._core.multiarray")


def _safe_dtype(spec, align=False, copy=False):
    if not isinstance(spec, str):
        raise UnsafePickleError(f"dtype {spec!r} is not a plain type code")
    dt = np.dtype(spec)
    if dt.kind not in _SAFE_KINDS or dt.fields is not None or dt.subdtype is not None:
        raise UnsafePickleError(f"dtype {spec!r} is not a plain numeric, string or object type")
    return np.dtype(spec)


def _safe_reconstruct(cls, shape, typecode):
    if cls is not np.ndarray:
        raise UnsafePickleError(f"array class {cls!r} is not numpy.ndarray")
    if not isinstance(typecode, (bytes, str)):
        raise UnsafePickleError("array type code is not a string")
    return np.ndarray.__new__(np.ndarray, (0,), np.dtype("b"))


def _safe_scalar(dtype, data=None):
    if not isinstance(dtype, np.dtype) or dtype.kind not in set("biufc"):
        raise UnsafePickleError(f"scalar of dtype {dtype!r} is not numeric")
    if not isinstance(data, bytes) or len(data) != dtype.itemsize:
        raise UnsafePickleError("scalar data does not match its dtype")
    return np.frombuffer(data, dtype=dtype)[0]


_ALLOWED = {
    ("numpy", "ndarray"): np.ndarray,
    ("numpy", "dtype"): _safe_dtype,
    **{(m, "_reconstruct"): _safe_reconstruct for m in _NUMPY_MODULES},
    **{(m, "scalar"): _safe_scalar for m in _NUMPY_MODULES},
}


class _RestrictedUnpickler(pickle.Unpickler):
    def find_class(self, module, name):
        try:
            return _ALLOWED[(module, name)]
        except KeyError:
            raise UnsafePickleError(f"it names {module}.{name}, which is not numpy's array rebuilding") from None

    def persistent_load(self, pid):
        raise UnsafePickleError("it uses persistent ids")


def _check_built(obj, depth: int = 0):
    """Every value of an object array must itself be a plain value (no dtype objects etc.)."""
    if depth > 64:
        raise UnsafePickleError("nesting deeper than 64 levels")
    if isinstance(obj, np.ndarray):
        if obj.dtype.kind == "O":
            for v in obj.ravel():
                _check_built(v, depth + 1)
        return
    if isinstance(obj, dict):
        for k, v in obj.items():
            _check_built(k, depth + 1)
            _check_built(v, depth + 1)
        return
    if isinstance(obj, (list, tuple)):
        for v in obj:
            _check_built(v, depth + 1)
        return
    if obj is None or isinstance(obj, (str, bytes, bool, int, float, complex, np.generic)):
        return
    raise UnsafePickleError(f"it holds a {type(obj).__name__}, not a plain value")


def loads_restricted(data: bytes):
    """Unpickle ``data`` admitting only plain values and numpy arrays (module docstring)."""
    try:
        obj = _RestrictedUnpickler(io.BytesIO(data)).load()
    except UnsafePickleError:
        raise
    except (pickle.UnpicklingError, EOFError, ValueError, TypeError, AttributeError, IndexError, KeyError) as exc:
        raise UnsafePickleError(f"it is not a readable pickle ({type(exc).__name__}: {exc})") from None
    _check_built(obj)
    return obj


def load_npy(path: str | Path):
    """The contents of a ``.npy`` file: a numeric array, or for an object array its Python
    value (``.item()`` of a 0-d array, the list of a 1-d one), unpickled safely.

    Raises :class:`UnsafePickleError` (one line naming the file and why) for a pickle that
    names anything but numpy's array rebuilding, and :class:`CmtError` for a file that is
    not a ``.npy`` file.
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise CmtError(f"cannot read {path}: {exc.strerror or exc}") from None
    buf = io.BytesIO(raw)
    try:
        version = np.lib.format.read_magic(buf)
        if version == (1, 0):
            shape, fortran, dtype = np.lib.format.read_array_header_1_0(buf)
        else:
            shape, fortran, dtype = np.lib.format.read_array_header_2_0(buf)
    except (ValueError, OSError, TypeError) as exc:
        raise CmtError(f"{path} is not a .npy file ({exc})") from None
    if dtype.hasobject:
        if dtype.kind != "O" or dtype.fields is not None:
            raise UnsafePickleError(f"{path}: refused: a structured array with objects")
        try:
            arr = loads_restricted(raw[buf.tell():])
        except UnsafePickleError as exc:
            raise UnsafePickleError(f"{path}: refused to unpickle: {exc}") from None
        if not isinstance(arr, np.ndarray) or arr.dtype.kind != "O":
            raise UnsafePickleError(f"{path}: refused: the pickle is not an object array")
        if arr.shape != tuple(shape):
            raise UnsafePickleError(f"{path}: refused: the pickled array's shape {arr.shape} is not the header's {tuple(shape)}")
        return arr.item() if arr.ndim == 0 else arr.tolist()
    try:
        return np.load(path, allow_pickle=False)
    except ValueError as exc:
        raise CmtError(f"cannot read {path}: {exc}") from None
