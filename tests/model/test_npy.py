import time

import numpy as np
import pytest

from model.errors import DatasetError
from model.io.npy import dumps_npy, loads_npy


def test_round_trip_is_byte_identical_on_real_files(samples_root):
    files = sorted((samples_root / "pc").glob("*.npy")) + sorted((samples_root / "pc_mask").glob("*.npy"))
    assert len(files) == 90
    for path in files:
        raw = path.read_bytes()
        assert dumps_npy(loads_npy(raw, str(path))) == raw


def test_enormous_declared_shape_is_refused_without_allocating():
    header = dumps_npy(np.zeros((2, 6)))
    hostile = header[:10] + header[10:].replace(b"(2, 6)", b"(9999999999999, 6)")
    start = time.perf_counter()
    with pytest.raises(DatasetError, match="truncated .npy"):
        loads_npy(hostile, "big.npy")
    assert time.perf_counter() - start < 1.0


@pytest.mark.parametrize("data,reason", [(b"", "empty"), (b"not an npy file at all", "not a valid"), (dumps_npy(np.zeros(100))[:-8], "truncated")])
def test_bad_bytes_are_named_errors(data, reason):
    with pytest.raises(DatasetError, match=f"f.npy: {reason}"):
        loads_npy(data, "f.npy")


def test_object_dtype_is_refused():
    import io

    buf = io.BytesIO()
    np.save(buf, np.array([1, "x"], dtype=object), allow_pickle=True)
    with pytest.raises(DatasetError, match="object dtype"):
        loads_npy(buf.getvalue(), "o.npy")
