"""Pickles as data, never as code: a restricted reader and a writer compatible with the public files.

Grasp-Anything-6D stores grasps and prompts as pickles, and a pickle can run any code on load.
``loads`` admits only what those files hold (numpy arrays and dtypes, tuples, lists, dicts,
str, bytes, numbers, bools, None); any other global, e.g. ``os.system`` in a ``__reduce__``
payload, is refused before it is resolved, so nothing runs. Before loading, every length an opcode
claims (a string, bytes, a protocol-4 frame) is checked against the bytes that follow, and every memo
index against the bytes before it: a corrupt field must be an error, not a multi-gigabyte
allocation (a few flipped bytes in a prompt file once made the loader take 23 GB). ``dumps`` writes protocol 4 with the
``numpy.core.multiarray`` names the public samples use, so numpy 1.x readers can load our files.
"""

from __future__ import annotations

import io
import pickle
import pickletools
from typing import Any

import numpy as np

from model.errors import UnsafePickleError

_RECONSTRUCT = np.ndarray.__reduce__(np.zeros(1))[0]
_SCALAR = np.float64(0).__reduce__()[0]

_ALLOWED: dict[tuple[str, str], Any] = {
    ("numpy.core.multiarray", "_reconstruct"): _RECONSTRUCT,
    ("numpy._core.multiarray", "_reconstruct"): _RECONSTRUCT,
    ("numpy.core.multiarray", "scalar"): _SCALAR,
    ("numpy._core.multiarray", "scalar"): _SCALAR,
    ("numpy", "ndarray"): np.ndarray,
    ("numpy", "dtype"): np.dtype,
}


class _RestrictedUnpickler(pickle.Unpickler):
    def __init__(self, data: bytes, source: str) -> None:
        super().__init__(io.BytesIO(data))
        self._source = source

    def find_class(self, module: str, name: str) -> Any:
        try:
            return _ALLOWED[(module, name)]
        except KeyError:
            raise UnsafePickleError(self._source, f"refused pickle global {module}.{name} (only plain data is loaded)") from None

    def persistent_load(self, pid: Any) -> Any:
        raise UnsafePickleError(self._source, "refused pickle persistent id")


def _check_plain(obj: Any, source: str, depth: int = 0) -> None:
    """Reject object arrays and foreign types that slipped through as values (defence in depth)."""
    if depth > 32:
        raise UnsafePickleError(source, "pickle nests deeper than 32 levels")
    if isinstance(obj, np.ndarray):
        if obj.dtype.hasobject:
            raise UnsafePickleError(source, "refused object-dtype array in pickle")
    elif isinstance(obj, (list, tuple)):
        for item in obj:
            _check_plain(item, source, depth + 1)
    elif isinstance(obj, dict):
        for key, value in obj.items():
            _check_plain(key, source, depth + 1)
            _check_plain(value, source, depth + 1)
    elif not isinstance(obj, (str, bytes, int, float, bool, complex, type(None), np.generic, np.dtype)):
        raise UnsafePickleError(source, f"refused {type(obj).__name__} in pickle")


def _check_lengths(data: bytes) -> None:
    """Walk the opcodes (no object is built): ``ValueError`` when a claimed length runs past the data."""
    for op, arg, pos in pickletools.genops(data):  # genops itself refuses a string or bytes longer than what remains
        if op.name == "FRAME" and arg > len(data) - pos - 9:  # 9: the FRAME opcode and its 8-byte length
            raise ValueError(f"a frame of {arg} bytes at offset {pos} runs past the end of the data")
        if op.name in ("PUT", "BINPUT", "LONG_BINPUT") and not 0 <= arg <= pos:
            # every memoised object takes at least a byte before it: a larger index is corrupt, and the
            # C unpickler would grow (and zero) its memo table to that size first
            raise ValueError(f"memo index {arg} at offset {pos} is larger than the data before it")


def loads(data: bytes, source: str = "<bytes>") -> Any:
    """Unpickle plain data only; ``source`` names the file in every error."""
    try:
        _check_lengths(data)
        obj = _RestrictedUnpickler(data, source).load()
    except UnsafePickleError:
        raise
    except (pickle.UnpicklingError, EOFError, ValueError, TypeError, AttributeError, IndexError, KeyError, MemoryError, RecursionError, OverflowError) as exc:
        from model.errors import DatasetError

        reason = "truncated or empty pickle" if isinstance(exc, EOFError) else f"unreadable pickle ({type(exc).__name__}: {exc})"
        raise DatasetError(source, reason) from None
    _check_plain(obj, source)
    return obj


class _CompatPickler(pickle._Pickler):  # the pure-Python pickler lets us name globals ourselves
    _NAMES = {id(_RECONSTRUCT): ("numpy.core.multiarray", "_reconstruct"), id(_SCALAR): ("numpy.core.multiarray", "scalar")}

    def save_global(self, obj: Any, name: str | None = None) -> None:
        names = self._NAMES.get(id(obj))
        if names is None:
            return super().save_global(obj, name)
        module, qualname = names
        self.save(module)
        self.save(qualname)
        self.write(pickle.STACK_GLOBAL)
        self.memoize(obj)


def dumps(obj: Any) -> bytes:
    """Pickle ``obj`` (plain data and numpy arrays) as the public Grasp-Anything-6D files are pickled."""
    buf = io.BytesIO()
    _CompatPickler(buf, protocol=4).dump(obj)
    return buf.getvalue()
