"""The thread policy: torch gets the cores other processes leave free, an override fixes it, BLAS runs on one thread."""

from __future__ import annotations

import sys
from pathlib import Path
import time

import pytest
import torch

from benchmarks.busy import busy
from model import threads


def test_the_free_cores_go_to_torch(monkeypatch):
    monkeypatch.delenv(threads.ENV, raising=False)
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    assert threads.torch_threads(others=0.0, n_cores=2) == 2
    assert threads.torch_threads(others=0.3, n_cores=2) == 2, "a core less than half taken still counts as free"
    assert threads.torch_threads(others=1.0, n_cores=2) == 1, "one busy process on two cores: one thread (two collapse)"
    assert threads.torch_threads(others=5.0, n_cores=2) == 1, "never fewer than one"
    assert threads.torch_threads(others=1.0, n_cores=8) == 7


def test_omp_num_threads_caps_the_automatic_count(monkeypatch):
    monkeypatch.delenv(threads.ENV, raising=False)
    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    assert threads.torch_threads(others=0.0, n_cores=8) == 1, "parallel evaluations started at one thread each stay there"


def test_the_override_fixes_the_count_and_a_bad_one_says_so(monkeypatch):
    monkeypatch.setenv(threads.ENV, "3")
    assert threads.torch_threads(others=2.0, n_cores=2) == 3
    monkeypatch.setenv(threads.ENV, "auto")
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    assert threads.torch_threads(others=0.0, n_cores=2) == 2
    monkeypatch.setenv(threads.ENV, "many")
    with pytest.raises(ValueError, match="LGRASP6D_THREADS"):
        threads.torch_threads()


def test_use_threads_sets_the_calling_threads_torch_count(monkeypatch):
    before = torch.get_num_threads()
    try:
        monkeypatch.setenv(threads.ENV, "1")
        assert threads.use_threads() == 1 and torch.get_num_threads() == 1
    finally:
        torch.set_num_threads(before)


def test_the_process_policy_puts_blas_on_one_thread():
    from threadpoolctl import threadpool_info

    threads.apply_process_policy()
    blas = [p for p in threadpool_info() if p["user_api"] == "blas"]
    assert blas and all(p["num_threads"] == 1 for p in blas)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the load monitor reads /proc/stat (Linux)")
def test_the_monitor_sees_another_process_keeping_a_core_busy_and_not_our_own_work():
    monitor = threads.LoadMonitor()
    x = torch.randn(600, 600)
    end = time.monotonic() + 1.2
    while time.monotonic() < end:  # this process's own work is not "other load"
        x = torch.tanh(x @ x) 
    own = monitor.others()
    with busy(1):
        time.sleep(1.2)
        loaded = monitor.others()
    assert loaded >= own + 0.6, f"one spinning process read as {loaded:.2f} cores against {own:.2f} before"


def test_the_thread_count_the_load_picks_does_not_change_the_grasps(ckpt, monkeypatch):
    """A seed means the same grasps on a quiet machine (2 threads) and a busy one (1 thread)."""
    import numpy as np

    from model.io.ga6d_io import Dataset
    from model.sampling.detector import Detector
    from model.sampling.pipeline import Pipeline
    from model.sampling.plan import DetectRequest

    ds = Dataset(Path(__file__).resolve().parents[2] / "scenes")
    points = ds.load_points(ds.scene_ids()[0])
    detector = Detector.from_checkpoint(ckpt)
    before = torch.get_num_threads()
    out = {}
    try:
        for n in ("1", "2"):
            monkeypatch.setenv(threads.ENV, n)
            out[n] = Pipeline(detector).run(points, DetectRequest("grasp the bowl", n=8, steps=4, seed=3))
            assert out[n].threads == int(n)
    finally:
        torch.set_num_threads(before)
    np.testing.assert_array_equal(out["1"].raw.vectors, out["2"].raw.vectors)
    np.testing.assert_array_equal(out["1"].poses, out["2"].poses)
