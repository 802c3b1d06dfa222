"""The bounded queue in front of the model: a full queue is a 503 with ``Retry-After``; load on loopback
gets only 200s and documented 503s, the same answers as single requests, and no memory growth."""

import ctypes
import gc
import os
import threading
from concurrent.futures import ThreadPoolExecutor
from concurrent.futures import TimeoutError as FutureTimeout
from pathlib import Path

import httpx
import pytest
from fastapi.testclient import TestClient

from benchmarks.load_test import run_load
from app.api.server import BackgroundServer
from app.api.service import ServiceState, create_app
from app.clouds.scene_sources import open_source
from model.sampling.detector import Detector

REPO = Path(__file__).resolve().parents[3]
SCENE, PROMPT = "synth-0-000000", "Grasp the red box"


@pytest.fixture(scope="module")
def detector(ckpt):
    return Detector.from_checkpoint(ckpt, device="cpu")


def test_a_full_queue_is_a_503_with_retry_after_and_a_clear_body(detector):
    state = ServiceState(open_source(REPO / "scenes"), detector, queue_size=1)
    client = TestClient(create_app(state))
    request = {"scene_id": SCENE, "prompt": PROMPT, "n": 4, "steps": 2}
    running, release = threading.Event(), threading.Event()

    def hold_the_worker():
        running.set()
        release.wait(60)

    pool = ThreadPoolExecutor(1)
    try:
        state.queue.submit(hold_the_worker)  # the one worker is busy with this ...
        assert running.wait(30), "the model worker never started the first job"
        state.queue.submit(lambda: release.wait(60))  # ... and this fills the queue of 1
        assert client.get("/healthz").json()["queue"] == {"pending": 1, "size": 1}
        answer = pool.submit(client.post, "/detect", json=request)
        try:
            r = answer.result(timeout=30)
        except FutureTimeout:
            pytest.fail("a request to a full queue waited for the model instead of being refused")
        assert r.status_code == 503, r.text
        retry_after = r.headers.get("retry-after")
        assert retry_after is not None and retry_after.isdigit() and int(retry_after) >= 1, r.headers
        assert r.json() == {"detail": f"the model is busy; retry in {retry_after} s"}
    finally:
        release.set()
        pool.shutdown()
    r = client.post("/detect", json=request)
    assert r.status_code == 200, "once the queue drains the same request is answered"
    assert len(r.json()["grasps"]) == 4


def _current_rss_mb() -> float:
    """Resident memory now (not the peak, which earlier tests already set), after freeing what is free."""
    gc.collect()
    try:
        ctypes.CDLL("libc.so.6").malloc_trim(0)  # hand freed heap back, so only live memory counts
    except (OSError, AttributeError):
        pass
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


@pytest.mark.skipif(not Path("/proc/self/statm").exists(), reason="reads the current RSS from /proc (Linux)")
def test_concurrent_clients_get_answers_or_503_and_memory_stays_flat(detector):
    state = ServiceState(open_source(REPO / "scenes"), detector, queue_size=2)
    server = BackgroundServer(state, port=0).start()
    url = f"http://127.0.0.1:{server.port}"
    try:
        # warm-up at the same concurrency: torch's first passes, thread stacks and malloc arenas
        run_load(url, SCENE, PROMPT, requests=8, clients=8, n=8, steps=3, seeds=2)
        before = _current_rss_mb()
        report = run_load(url, SCENE, PROMPT, requests=32, clients=8, n=8, steps=3, seeds=2)
        growth = _current_rss_mb() - before
        with httpx.Client(base_url=url) as c:
            assert c.get("/healthz").json()["queue"]["pending"] == 0
    finally:
        server.stop()
    assert set(report.statuses) <= {200, 503}, report.statuses
    assert report.statuses[200] == 32, "every request was answered after its retries"
    assert report.mismatches == 0, "concurrent answers equal the single-request answer for the seed"
    # 34 detections after the warm-up (32 + 2 references); measured growth on the 2-core machine: within +-10 MB
    assert growth < 32, f"resident memory grew {growth:.0f} MB over 34 detections"
