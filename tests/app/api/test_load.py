"""A bounded load test on loopback: only 200s and documented 503s, same answers as single requests, bounded memory."""

from pathlib import Path

from app.api.load_test import run_load
from app.api.server import BackgroundServer
from app.api.service import ServiceState
from app.scene_sources import open_source
from model.detector import Detector

REPO = Path(__file__).resolve().parents[3]


def test_concurrent_clients_get_answers_or_503(ckpt):
    state = ServiceState(open_source(REPO / "scenes"), Detector.from_checkpoint(ckpt, device="cpu"), queue_size=2)
    server = BackgroundServer(state, port=0).start()
    try:
        report = run_load(f"http://127.0.0.1:{server.port}", "synth-0-000000", "Grasp the red box",
                          requests=40, clients=8, n=8, steps=3, seeds=2)
    finally:
        server.stop()
    assert set(report.statuses) <= {200, 503}, report.statuses
    assert report.statuses[200] == 40, "every request was answered after its retries"
    assert report.statuses.get(503, 0) > 0, "a queue of 2 must turn some of 8 concurrent clients away"
    assert report.mismatches == 0
    assert report.rss_growth_mb < 300
