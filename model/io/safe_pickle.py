"""Pickles as data, never as code: a restricted reader and a writer compatible with the public files.

Grasp-Anything-6D stores grasps and prompts as pickles, and a pickle can run any code on load.
``loads`` admits only what those files hold (numpy arrays and dtypes, tuples, lists, dicts,
str, bytes, numbers, bools, None); any other global, e.g. ``os.system`` in a ``__reduce__``
payload, is refused before it is resolved, so nothing runs. numpy arrays, dtypes and scalars are
built here from their checked descriptions (shape, type code, bytes); numpy's own ``__setstate__``,
which crafted states crash, never runs. Before loading, every length an opcode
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

class _Unbuilt:
    """A numpy object as the pickle describes it, built only after its description is checked.

    numpy's own ``ndarray.__setstate__`` and ``dtype.__setstate__`` trust their input: crafted states
    made the C code raise ``SystemError`` and, once, crash the process (atheris, issue 20). So the
    unpickler never hands a state to numpy; :func:`_build` checks it and makes the object from bytes.
    """

    def __init__(self, *args: Any) -> None:
        self.args, self.state = args, None

    def __setstate__(self, state: Any) -> None:
        self.state = state


class _Array(_Unbuilt):  # numpy.core.multiarray._reconstruct(ndarray, (0,), b"b"), then the array's state
    pass


class _Dtype(_Unbuilt):  # numpy.dtype("f8", False, True), then the dtype's state
    pass


class _Scalar(_Unbuilt):  # numpy.core.multiarray.scalar(dtype, bytes)
    pass


class _NdarrayClass:
    """Stands for ``numpy.ndarray`` as ``_reconstruct``'s first argument; calling it (an allocation of any shape) is refused."""

    def __call__(self, *args: Any) -> Any:
        raise ValueError("a pickle may not call numpy.ndarray directly")


_NDARRAY = _NdarrayClass()
_ALLOWED: dict[tuple[str, str], Any] = {
    ("numpy.core.multiarray", "_reconstruct"): _Array,
    ("numpy._core.multiarray", "_reconstruct"): _Array,
    ("numpy.core.multiarray", "scalar"): _Scalar,
    ("numpy._core.multiarray", "scalar"): _Scalar,
    ("numpy", "ndarray"): _NDARRAY,
    ("numpy", "dtype"): _Dtype,
}
_KINDS = "biufcSU"  # bool, integers, floats, complex, bytes and str: what the dataset's arrays hold


class _RestrictedUnpickler(pickle.Unpickler):
    def __init__(self, data: bytes, source: str) -> None:
        super().__init__(io.BytesIO(data))
        self._source = source

    def find_class(self, module: str, name: str) -> Any:
        try:
            return _ALLOWED[(module, name)]
        except KeyError:
            where = f"{module}.{name}"
            shown = where if where.isprintable() else ascii(where)  # a crafted name must not break the one-line message
            raise UnsafePickleError(self._source, f"refused pickle global {shown[:100]} (only plain data is loaded)") from None

    def persistent_load(self, pid: Any) -> Any:
        raise UnsafePickleError(self._source, "refused pickle persistent id")


def _dtype(d: Any, source: str) -> np.dtype:
    """A plain (non-object, non-structured) dtype from its checked description."""
    if not isinstance(d, _Dtype) or not d.args or not isinstance(d.args[0], str):
        raise UnsafePickleError(source, "refused a numpy dtype that is not given by a type code")
    try:
        dt = np.dtype(d.args[0])
    except TypeError:
        raise ValueError(f"unknown numpy type code {d.args[0][:20]!r}") from None
    if dt.hasobject:
        raise UnsafePickleError(source, "refused object-dtype array in pickle")
    if dt.kind not in _KINDS or dt.fields is not None or dt.subdtype is not None:
        raise UnsafePickleError(source, f"refused numpy dtype {dt.str} (only plain numbers, bools and strings are loaded)")
    if d.state is not None:
        canonical = dt.__reduce__()[2]
        order = d.state[1] if isinstance(d.state, tuple) and len(d.state) == len(canonical) else None
        if order not in ("<", ">", "|", "=") or tuple(d.state[2:]) != tuple(canonical[2:]):
            raise ValueError(f"a numpy dtype state that does not describe {dt.str}")
        if order in "<>" and dt.newbyteorder(order) != dt:  # keep numpy's shared native dtype when it is the same
            dt = dt.newbyteorder(order)
    if dt.itemsize == 0:
        raise ValueError(f"numpy dtype {dt.str} has zero-size items")
    return dt


def _array(a: _Array, source: str) -> np.ndarray:
    state = a.state
    if not (isinstance(state, tuple) and len(state) == 5 and isinstance(state[1], tuple)):
        raise ValueError("a numpy array state must be (version, shape, dtype, fortran, bytes)")
    _, shape, d, fortran, raw = state
    dt = _dtype(d, source)
    if not isinstance(raw, bytes):
        raise ValueError("a numpy array's data must be bytes")
    if not all(isinstance(n, int) and not isinstance(n, bool) and 0 <= n for n in shape):
        raise ValueError(f"a numpy array shape must be non-negative integers, got {shape!r:.60}")
    count = int(np.prod(shape, dtype=object))
    if count * dt.itemsize != len(raw):
        raise ValueError(f"a numpy array of shape {shape} {dt.str} needs {count * dt.itemsize} bytes, the pickle holds {len(raw)}")
    return np.frombuffer(raw, dt, count).reshape(shape, order="F" if fortran else "C").copy()


def _build(obj: Any, source: str, depth: int = 0) -> Any:
    """The loaded value with its numpy parts built from checked descriptions; foreign values refused."""
    if depth > 32:
        raise UnsafePickleError(source, "pickle nests deeper than 32 levels")
    if isinstance(obj, _Array):
        return _array(obj, source)
    if isinstance(obj, _Dtype):
        return _dtype(obj, source)
    if isinstance(obj, _Scalar):
        if len(obj.args) != 2 or not isinstance(obj.args[1], bytes):
            raise ValueError("a numpy scalar must be (dtype, bytes)")
        dt = _dtype(obj.args[0], source)
        if len(obj.args[1]) != dt.itemsize:
            raise ValueError(f"a numpy {dt.str} scalar needs {dt.itemsize} bytes")
        return np.frombuffer(obj.args[1], dt, 1)[0]
    if isinstance(obj, list):
        return [_build(item, source, depth + 1) for item in obj]
    if isinstance(obj, tuple):
        return tuple(_build(item, source, depth + 1) for item in obj)
    if isinstance(obj, dict):
        return {_build(k, source, depth + 1): _build(v, source, depth + 1) for k, v in obj.items()}
    if isinstance(obj, (str, bytes, int, float, bool, complex, type(None))):
        return obj
    raise UnsafePickleError(source, f"refused {type(obj).__name__} in pickle")


def _check_lengths(data: bytes) -> None:
    """Walk the opcodes (no object is built): ``ValueError`` when a claimed length runs past the data."""
    frame_end = 0
    for op, arg, pos in pickletools.genops(data):  # genops itself refuses a string or bytes longer than what remains
        if op.name == "FRAME":
            if arg > len(data) - pos - 9:  # 9: the FRAME opcode and its 8-byte length
                raise ValueError(f"a frame of {arg} bytes at offset {pos} runs past the end of the data")
            if pos < frame_end:  # CPython's file unpickler took 20 GB on a 130-byte pickle of nested frames (atheris)
                raise ValueError(f"a frame starts at offset {pos}, inside the frame that ends at {frame_end}")
            frame_end = pos + 9 + arg
        if op.name in ("PUT", "BINPUT", "LONG_BINPUT") and not 0 <= arg <= pos:
            # every memoised object takes at least a byte before it: a larger index is corrupt, and the
            # C unpickler would grow (and zero) its memo table to that size first
            raise ValueError(f"memo index {arg} at offset {pos} is larger than the data before it")


def loads(data: bytes, source: str = "<bytes>") -> Any:
    """Unpickle plain data only; ``source`` names the file in every error."""
    try:
        _check_lengths(data)
        obj = _build(_RestrictedUnpickler(data, source).load(), source)
    except UnsafePickleError:
        raise
    except Exception as exc:  # anything else the unpickler or numpy's constructors raise on hostile bytes: unreadable
        # (atheris found SystemError from ndarray.__setstate__ and SyntaxError from a dtype string, beside the usual ones)
        from model.errors import DatasetError

        reason = "truncated or empty pickle" if isinstance(exc, EOFError) else f"unreadable pickle ({type(exc).__name__}: {exc})"
        raise DatasetError(source, reason) from None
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
