"""REST API under load on loopback: 200 detection requests from 8 concurrent clients.

Run: ``python -m benchmarks.bench_api_load [--requests 200] [--clients 8] [--checkpoint CKPT]``.
Baseline in the same run: the same requests sent one at a time by one client. Reports status
counts (only 200 and the documented 503 are allowed), latency percentiles, throughput, peak-RSS
growth, and whether every answer equals the single-request answer for its seed.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]

from benchmarks.load_test import run_load
from model.threads import apply_process_policy
from app.api.server import BackgroundServer
from app.api.service import ServiceState
from app.clouds.scene_sources import open_source
from model.io.checkpoint import save_checkpoint
from model.sampling.detector import Detector
from model.network.network import LGrasp6DNet

SHIPPED = ROOT / "checkpoints" / "lgrasp6d-minilm.pt"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--requests", type=int, default=200)
    ap.add_argument("--clients", type=int, default=8)
    ap.add_argument("--checkpoint")
    ap.add_argument("--n", type=int, default=16)
    ap.add_argument("--steps", type=int, default=10)
    args = ap.parse_args()
    apply_process_policy()  # as every front end does
    path = Path(args.checkpoint) if args.checkpoint else SHIPPED
    if not path.is_file():
        torch.manual_seed(0)
        path = Path(tempfile.mkdtemp()) / "random.pt"
        save_checkpoint(path, LGrasp6DNet(384).state_dict(), {"dim": 384, "T": 200, "schedule": "paper", "width": "normalized"}, "minilm")
    state = ServiceState(open_source(ROOT / "scenes"), Detector.from_checkpoint(path, device="cpu"), queue_size=8)
    server = BackgroundServer(state, port=0).start()
    url = f"http://127.0.0.1:{server.port}"
    try:
        kw = dict(n=args.n, steps=args.steps, seeds=4)
        serial = run_load(url, "synth-0-000000", "Grasp the red box", requests=max(8, args.requests // 10), clients=1, **kw)
        load = run_load(url, "synth-0-000000", "Grasp the red box", requests=args.requests, clients=args.clients, **kw)
    finally:
        server.stop()
    print(f"\nREST /detect on loopback, n={args.n}, DDIM-{args.steps} with NPG, queue 8, {torch.get_num_threads()} torch threads\n")
    print("| run | requests | statuses | p50 ms | p90 ms | p99 ms | answers/s | ratio to baseline |")
    print("|---|---|---|---|---|---|---|---|")
    for name, r in (("baseline: 1 client, one at a time", serial), (f"{args.clients} concurrent clients", load)):
        print(f"| {name} | {r.requests} | {dict(sorted(r.statuses.items()))} | {r.percentile(50):.0f} | {r.percentile(90):.0f} | "
              f"{r.percentile(99):.0f} | {r.throughput:.2f} | {r.throughput / serial.throughput:.2f} |")
    print(f"\nmismatches vs single requests: {load.mismatches}; peak RSS growth during the load: {load.rss_growth_mb:.0f} MB")
    ok = set(load.statuses) <= {200, 503} and load.mismatches == 0
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
