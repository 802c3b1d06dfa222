"""Viewer latency: prompt typed -> final, checked and ranked grippers in the scene.

Run: ``python -m benchmarks.bench_viewer [--checkpoint CKPT] [--repeats N]``. Uses the shipped
checkpoint when present (else random weights of the same shape) and a demo scene from
``scenes/``. The baseline, measured in the same run, is the bare ``Detector.detect`` of 64 grasps
(DDIM-20, with and without NPG) on the viewer's worker thread, what the viewer showed before the
detection pipeline. The viewer now runs the pipeline (K x 64 candidates, checks, repair,
ranking), live denoising updates, this sample's raw and delivered metrics and the scene update.
Each repeat uses a new seed, so the scene is encoded afresh (a further prompt with the same seed
reuses the encoding; ``bench_pipeline.py`` measures that). Budget (DESIGN.md): 0.5 s.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]

import viser

from app.clouds.scene_sources import open_source
from app.viewer.result import DetectSettings
from app.viewer.session import ViewerSession
from app.viewer.tab import ViewerTab
from app.viewer.worker import on_worker
from model.io.checkpoint import save_checkpoint
from model.defaults import DEFAULT_OVERSAMPLE
from model.sampling.detector import Detector
from model.network.network import LGrasp6DNet

BUDGET_S = 0.5
SHIPPED = ROOT / "checkpoints" / "lgrasp6d-minilm.pt"


def _checkpoint(path: str | None) -> tuple[Path, str]:
    if path:
        return Path(path), path
    if SHIPPED.is_file():
        return SHIPPED, "shipped checkpoint"
    torch.manual_seed(0)
    tmp = Path(tempfile.mkdtemp()) / "random.pt"
    save_checkpoint(tmp, LGrasp6DNet(384).state_dict(), {"dim": 384, "T": 200, "schedule": "paper", "width": "normalized"}, "minilm")
    return tmp, "random weights"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--checkpoint")
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args()
    path, what = _checkpoint(args.checkpoint)
    detector = on_worker(Detector.from_checkpoint, path, device="cpu")  # as the viewer does: torch on one thread only
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        session = ViewerTab(ViewerSession(server, open_source(ROOT / "scenes"), detector)).session
        prompt = session.scene.prompts[0]
        settings = DetectSettings(prompt=prompt)
        points = session.scene.points
        on_worker(detector.detect, points, prompt)  # warm-up (text cache, allocator)
        session.detect(settings)
        session.wait()

        times = {}
        for npg in (True, False):  # the paper's guided sampling (3 branches) and the plain conditional model
            bare, viewer = [], []
            for i in range(args.repeats):
                t0 = time.perf_counter()  # on the viewer's own worker thread, as the viewer runs it
                on_worker(detector.detect, points, prompt, n=64, seed=i, npg=npg)
                bare.append(time.perf_counter() - t0)
                t0 = time.perf_counter()
                session.detect(DetectSettings(prompt=prompt, seed=100 + 10 * npg + i, npg=npg))  # a new seed: the scene is encoded
                session.wait()
                viewer.append(time.perf_counter() - t0)
            times[npg] = statistics.median(bare), statistics.median(viewer)
    finally:
        server.stop()
    print(f"\nviewer latency, {what}, scene {session.scene.id}, {torch.get_num_threads()} torch threads, median of {args.repeats}"
          f" (the checkpoint's default: {'NPG' if detector.default_npg else 'no NPG'})\n")
    print("| path | seconds | ratio to baseline | budget |")
    print("|---|---|---|---|")
    for npg, (b, v) in times.items():
        label = "NPG" if npg else "no NPG"
        print(f"| baseline: Detector.detect (DDIM-20, {label}, 64 grasps) | {b:.3f} | 1.00 | |")
        print(f"| viewer, {label}: prompt -> delivered grippers (K = {DEFAULT_OVERSAMPLE}) | {v:.3f} | {v / b:.2f} | "
              f"{BUDGET_S} s {'met' if v <= BUDGET_S else 'MISSED'} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
