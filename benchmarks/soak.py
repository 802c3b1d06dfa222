"""Soak: the viewer with several browser-like clients and the API under load, for a fixed time on loopback.

Run: ``python -m benchmarks.soak [--minutes 10] [--viewer-clients 3] [--api-clients 4]``.
Viewer clients are real websocket connections speaking viser's protocol (each gets its own
session); each session is driven with its own prompt, grasp count and seed, and every finished
result is checked against what that session asked for (no crosstalk). API clients send /detect
requests with seeds from a small set, each answer checked against the single-request answer.
Request counts are bounded by time and by ``--max-requests``. Prints requests served, latency
percentiles, 503s, mismatches, and the process's RSS at the start, the peak, and the end.
"""

from __future__ import annotations

import argparse
import sys
import threading
import time
from pathlib import Path

import httpx
import msgspec
import numpy as np
import viser
from websockets.sync.client import connect

ROOT = Path(__file__).resolve().parents[1]

from app.api.server import BackgroundServer
from app.api.service import ServiceState
from app.clouds.scene_sources import open_source
from app.viewer.main import Viewer
from app.viewer.result import DetectSettings
from model.sampling.detector import Detector

SHIPPED = ROOT / "checkpoints" / "lgrasp6d-minilm.pt"


def rss_mb() -> float:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return float("nan")


def fake_browser(port: int, stop: threading.Event) -> None:
    """A websocket client that registers with viser (first camera message) and drains what it is sent."""
    ws = connect(f"ws://127.0.0.1:{port}", subprotocols=[f"viser-v{viser.__version__}"], max_size=None)
    ws.send(msgspec.msgpack.encode({"type": "ViewerCameraMessage", "wxyz": (1, 0, 0, 0), "position": (0, 0, 0), "fov": 1.0,
                                    "near": 0.01, "far": 100.0, "image_height": 720, "image_width": 1280,
                                    "look_at": (0, 0, 1), "up_direction": (0, 0, 1)}))
    while not stop.is_set():
        try:
            ws.recv(timeout=0.5)
        except TimeoutError:
            pass
        except Exception:  # noqa: BLE001 - the server closed: the soak is over
            break
    ws.close()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--viewer-clients", type=int, default=3)
    ap.add_argument("--api-clients", type=int, default=4)
    ap.add_argument("--max-requests", type=int, default=5000)
    ap.add_argument("--checkpoint", default=str(SHIPPED))
    args = ap.parse_args()

    detector = Detector.from_checkpoint(args.checkpoint, device="cpu")
    source = open_source(ROOT / "scenes")
    viewer = Viewer(source, detector, port=0)
    api = BackgroundServer(ServiceState(source, detector, queue_size=8), port=0).start()
    stop = threading.Event()
    browsers = [threading.Thread(target=fake_browser, args=(viewer.port, stop), daemon=True) for _ in range(args.viewer_clients)]
    for b in browsers:
        b.start()
    deadline_connect = time.monotonic() + 30
    while len(viewer.sessions) < args.viewer_clients and time.monotonic() < deadline_connect:
        time.sleep(0.1)
    sessions = list(viewer.sessions.values())
    rss0, peak = rss_mb(), rss_mb()
    lock = threading.Lock()
    stats = {"viewer": 0, "viewer_mismatch": 0, "api": 0, "api_503": 0, "api_mismatch": 0, "api_other": 0}
    latencies: list[float] = []
    end = time.monotonic() + args.minutes * 60
    budget = iter(range(args.max_requests))

    def drive(k: int, session) -> None:
        rng = np.random.default_rng(k)
        while time.monotonic() < end and next(budget, None) is not None:
            settings = DetectSettings(prompt=session.scene.prompts[k % len(session.scene.prompts)], n=int(rng.integers(4, 32)),
                                      steps=int(rng.integers(3, 15)), seed=int(rng.integers(0, 1000)))
            session.detect(settings)
            result = session.wait(120)
            with lock:
                stats["viewer"] += 1
                if result is None or result.settings != settings or len(result.detection.widths) != settings.n:
                    stats["viewer_mismatch"] += 1

    body = lambda s: {"scene_id": "synth-0-000003", "prompt": "Grasp the red mug", "n": 16, "steps": 10, "seed": s}  # noqa: E731
    with httpx.Client(base_url=f"http://127.0.0.1:{api.port}", timeout=120) as c:
        reference = {s: c.post("/detect", json=body(s)).json()["grasps"] for s in range(3)}

    def hammer(k: int) -> None:
        with httpx.Client(base_url=f"http://127.0.0.1:{api.port}", timeout=120) as c:
            while time.monotonic() < end and next(budget, None) is not None:
                seed = k % 3
                t0 = time.perf_counter()
                r = c.post("/detect", json=body(seed))
                with lock:
                    if r.status_code == 200:
                        stats["api"] += 1
                        latencies.append((time.perf_counter() - t0) * 1e3)
                        stats["api_mismatch"] += r.json()["grasps"] != reference[seed]
                    elif r.status_code == 503:
                        stats["api_503"] += 1
                    else:
                        stats["api_other"] += 1
                if r.status_code == 503:
                    time.sleep(0.2)

    workers = [threading.Thread(target=drive, args=(k, s)) for k, s in enumerate(sessions)]
    workers += [threading.Thread(target=hammer, args=(k,)) for k in range(args.api_clients)]
    start = time.monotonic()
    for w in workers:
        w.start()
    samples = []  # (minute, RSS MB) once a minute: bounded memory shows as a flat series
    while any(w.is_alive() for w in workers):
        peak = max(peak, rss_mb())
        elapsed = time.monotonic() - start
        if not samples or elapsed >= 60 * len(samples):
            samples.append((elapsed / 60, rss_mb()))
        time.sleep(1.0)
    seconds = time.monotonic() - start
    stop.set()
    api.stop()
    viewer.stop()
    p = np.percentile(latencies, [50, 90, 99]) if latencies else [float("nan")] * 3
    print(f"\nsoak: {seconds / 60:.1f} min, {len(sessions)} viewer sessions, {args.api_clients} API clients\n")
    print("| measure | value |")
    print("|---|---|")
    print(f"| viewer detections finished | {stats['viewer']} (mismatched settings/results: {stats['viewer_mismatch']}) |")
    print(f"| API answers 200 | {stats['api']} ({stats['api'] / seconds:.2f}/s); 503 {stats['api_503']}; other {stats['api_other']} |")
    print(f"| API latency p50 / p90 / p99 | {p[0]:.0f} / {p[1]:.0f} / {p[2]:.0f} ms |")
    print(f"| API answers differing from the single-request answer | {stats['api_mismatch']} |")
    print(f"| RSS start / peak / end | {rss0:.0f} / {peak:.0f} / {rss_mb():.0f} MB |")
    print(f"| RSS each minute | {', '.join(f'{m:.0f} min {r:.0f} MB' for m, r in samples)} |")
    bad = stats["viewer_mismatch"] + stats["api_mismatch"] + stats["api_other"]
    return 0 if bad == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
