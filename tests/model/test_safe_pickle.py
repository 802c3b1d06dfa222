import os
import pickle

import numpy as np
import pytest

from model.io import safe_pickle
from model.errors import DatasetError, UnsafePickleError


class _Payload:
    def __init__(self, marker: str) -> None:
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def test_reduce_payload_is_refused_and_nothing_runs(tmp_path):
    marker = tmp_path / "pwned"
    data = pickle.dumps((np.zeros((1, 4, 4)), _Payload(str(marker))))
    assert pickle.loads(pickle.dumps(1)) == 1  # sanity: plain pickle works here
    with pytest.raises(UnsafePickleError, match=r"bad\.pkl: refused pickle global (posix|os)\.system"):
        safe_pickle.loads(data, "bad.pkl")
    assert not marker.exists()


@pytest.mark.parametrize(
    "payload",
    [
        b"cbuiltins\neval\n(S'1+1'\ntR.",
        b"csubprocess\nPopen\n(S'true'\ntR.",
        pickle.dumps(type("Exec", (), {"__reduce__": lambda self: (exec, ("import os",))})(), protocol=4),
        pickle.dumps(_Payload("x"), protocol=0),
    ],
)
def test_other_globals_are_refused(payload):
    with pytest.raises(UnsafePickleError):
        safe_pickle.loads(payload, "x")


def test_object_arrays_and_foreign_values_are_refused():
    with pytest.raises(UnsafePickleError, match="object-dtype"):
        safe_pickle.loads(pickle.dumps(np.array([1, "a"], dtype=object)), "x")


def test_truncated_and_empty_pickles_are_dataset_errors():
    good = safe_pickle.dumps((np.eye(4)[None], np.array([0.1])))
    for data in (b"", good[: len(good) // 2]):
        with pytest.raises(DatasetError, match="f: "):
            safe_pickle.loads(data, "f")


def test_round_trip_is_byte_identical_on_the_real_samples(samples_root):
    files = sorted((samples_root / "grasp").iterdir()) + sorted((samples_root / "grasp_prompt").iterdir())
    assert len(files) == 100
    for path in files:
        raw = path.read_bytes()
        assert safe_pickle.dumps(safe_pickle.loads(raw, str(path))) == raw, path.name


def test_plain_data_round_trips():
    obj = (np.arange(12, dtype=np.float64).reshape(3, 4), ["a", "b"], {"k": 1.5}, None, True, np.float64(2.0))
    back = safe_pickle.loads(safe_pickle.dumps(obj))
    np.testing.assert_array_equal(back[0], obj[0])
    assert back[1:5] == obj[1:5] and back[5] == 2.0


@pytest.mark.parametrize("where", ["frame", "bytes", "memo"])
def test_a_corrupt_length_field_is_an_error_not_a_huge_allocation(where):
    """A few flipped bytes in a prompt file once made the loader take 23 GB before failing."""
    import resource

    if where == "frame":  # protocol 4 opens with a FRAME whose 8-byte length follows the 3-byte header
        data = bytearray(safe_pickle.dumps(["Grasp the red box", "Grasp the blue mug"]))
        assert data[2] == pickle.FRAME[0]
        data[3:11] = (1 << 40).to_bytes(8, "little")
    elif where == "bytes":  # BINBYTES8 claiming a terabyte
        data = bytearray(pickle.PROTO + bytes([4]) + pickle.BINBYTES8 + (1 << 40).to_bytes(8, "little") + b"abc" + pickle.STOP)
    else:  # a memo slot two billion entries out: the C unpickler would zero a 16 GB table to store it
        data = bytearray(pickle.PROTO + bytes([4]) + pickle.EMPTY_LIST + pickle.LONG_BINPUT + (2**31).to_bytes(4, "little")
                         + pickle.STOP)
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    with pytest.raises(DatasetError, match="prompts.pkl"):
        safe_pickle.loads(bytes(data), "prompts.pkl")
    grew_mb = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before) / 1024
    assert grew_mb < 100, f"the peak memory grew {grew_mb:.0f} MB"
