"""A bounded load test of a running service: N requests from K concurrent clients on loopback.

Used by the test suite (small) and ``python -m benchmarks.bench_api_load`` (200 requests, 8 clients).
Each client sends detection requests for one scene with a seed from a small set; a 503 is retried
after a short back-off (at most its ``Retry-After``); the report has status counts, latency percentiles, throughput, the
process's peak RSS growth, and whether every 200 matched the single-request answer for its seed.
"""

from __future__ import annotations

import resource
import threading
import time
from dataclasses import dataclass

import httpx
import numpy as np


@dataclass
class LoadReport:
    requests: int
    statuses: dict[int, int]
    latencies_ms: list[float]
    seconds: float
    mismatches: int
    rss_growth_mb: float

    def percentile(self, q: float) -> float:
        return float(np.percentile(self.latencies_ms, q)) if self.latencies_ms else float("nan")

    @property
    def throughput(self) -> float:
        return self.statuses.get(200, 0) / self.seconds


def _rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def run_load(base_url: str, scene_id: str, prompt: str, *, requests: int = 200, clients: int = 8, n: int = 16,
             steps: int = 10, seeds: int = 4, retries: int = 1000, backoff: float = 0.05) -> LoadReport:
    body = lambda seed: {"scene_id": scene_id, "prompt": prompt, "n": n, "steps": steps, "seed": seed}  # noqa: E731
    with httpx.Client(base_url=base_url, timeout=120) as c:
        reference = {s: c.post("/detect", json=body(s)).json()["grasps"] for s in range(seeds)}
    rss0 = _rss_mb()
    lock = threading.Lock()
    statuses: dict[int, int] = {}
    latencies: list[float] = []
    mismatches = 0
    counter = iter(range(requests))

    def client() -> None:
        nonlocal mismatches
        with httpx.Client(base_url=base_url, timeout=120) as c:
            while True:
                with lock:
                    k = next(counter, None)
                if k is None:
                    return
                seed = k % seeds
                start = time.perf_counter()
                for _ in range(retries):
                    r = c.post("/detect", json=body(seed))
                    with lock:
                        statuses[r.status_code] = statuses.get(r.status_code, 0) + 1
                    if r.status_code != 503:
                        break
                    time.sleep(min(float(r.headers.get("retry-after", "1")), backoff))
                elapsed = (time.perf_counter() - start) * 1e3
                with lock:
                    latencies.append(elapsed)
                    if r.status_code == 200 and r.json()["grasps"] != reference[seed]:
                        mismatches += 1

    start = time.perf_counter()
    threads = [threading.Thread(target=client) for _ in range(clients)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    return LoadReport(requests, statuses, latencies, time.perf_counter() - start, mismatches, _rss_mb() - rss0)
