"""The benchmarks' --busy load: K processes spin inside the block and are gone after it, an error included."""

from __future__ import annotations

import os
import time

import pytest

from benchmarks.busy import busy


def _children() -> set[int]:
    out = set()
    for pid in os.listdir("/proc"):
        if pid.isdigit():
            try:
                with open(f"/proc/{pid}/stat") as f:
                    if int(f.read().rsplit(")", 1)[1].split()[1]) == os.getpid():
                        out.add(int(pid))
            except (OSError, ValueError, IndexError):
                pass
    return out


@pytest.mark.skipif(not os.path.isdir("/proc/self"), reason="counts child processes through /proc (Linux)")
def test_busy_starts_k_spinners_and_stops_them_even_on_an_error():
    before = _children()
    with pytest.raises(RuntimeError):
        with busy(2, settle_s=0.2) as k:
            assert k == 2
            spinners = _children() - before
            assert len(spinners) == 2
            cpu0 = {p: open(f"/proc/{p}/stat").read().rsplit(")", 1)[1].split()[11] for p in spinners}
            time.sleep(0.3)
            cpu1 = {p: open(f"/proc/{p}/stat").read().rsplit(")", 1)[1].split()[11] for p in spinners}
            assert all(int(cpu1[p]) > int(cpu0[p]) for p in spinners), "each spinner burns CPU"
            raise RuntimeError("a failing benchmark")
    assert not (_children() - before), "no spinner outlives the block"
    with pytest.raises(ValueError):
        with busy(-1):
            pass
