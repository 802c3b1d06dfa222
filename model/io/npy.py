"""Reading ``.npy`` bytes with the header checked first, so a hostile file cannot make us allocate.

``np.load`` trusts the declared shape; a 100-byte file that declares a terabyte array would be
allocated before the read fails. Here the header is parsed, the declared size is compared with
the bytes actually present, and only then is the array built (never with pickled objects).
"""

from __future__ import annotations

import io

import numpy as np
from numpy.lib import format as npformat

from model.errors import DatasetError, first_line


def loads_npy(data: bytes, source: str = "<bytes>") -> np.ndarray:
    """Parse ``.npy`` bytes into an array; ``source`` names the file in every error."""
    if not data:
        raise DatasetError(source, "empty file")
    buf = io.BytesIO(data)
    try:
        version = npformat.read_magic(buf)
        if version == (1, 0):
            shape, fortran, dtype = npformat.read_array_header_1_0(buf, max_header_size=10000)
        elif version in ((2, 0), (3, 0)):
            shape, fortran, dtype = npformat.read_array_header_2_0(buf, max_header_size=10000)
        else:
            raise ValueError(f"unsupported .npy version {version}")
    except Exception as exc:  # numpy's header parser can raise ValueError, SyntaxError, tokenize errors, ...
        raise DatasetError(source, f"not a valid .npy file ({first_line(exc)})") from None
    if dtype.hasobject:
        raise DatasetError(source, "refused .npy with object dtype (it would need pickle)")
    if dtype.itemsize == 0:  # e.g. '|V0' or '<U0': numpy cannot read a buffer of zero-size items (atheris)
        raise DatasetError(source, f"refused .npy with zero-size items (dtype {dtype.str})")
    count = 1
    for dim in shape:
        count *= int(dim)
    need = count * dtype.itemsize
    have = len(data) - buf.tell()
    if have < need:
        raise DatasetError(source, f"truncated .npy: header declares {tuple(shape)} {dtype} ({need} bytes) but {have} bytes follow")
    arr = np.frombuffer(data, dtype=dtype, count=count, offset=buf.tell())
    arr = arr.reshape(shape, order="F" if fortran else "C")
    return arr.copy()


def dumps_npy(array: np.ndarray) -> bytes:
    """``np.save`` into bytes (no pickle)."""
    buf = io.BytesIO()
    np.save(buf, np.asarray(array), allow_pickle=False)
    return buf.getvalue()
