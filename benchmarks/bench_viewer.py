"""Viewer latency: prompt typed -> first checked grippers -> final, checked and ranked grippers in the scene.

Run: ``python -m benchmarks.bench_viewer [--checkpoint CKPT] [--repeats N] [--busy K] [--json]``. Uses the
shipped checkpoint when present (else random weights of the same shape) and the demo scenes in
``scenes/``. The baseline, measured in the same run, is the bare ``Detector.detect`` of 64 grasps
(DDIM-20, with and without NPG) on the viewer's worker thread at torch's and numpy's default threads:
what the viewer showed before the detection pipeline. The viewer runs the pipeline (K x 64
candidates, checks, repair, ranking, its thread policy), shows the first round's checked grippers
early, then this sample's raw and delivered metrics and the scene update. Two cases:

* **prompt on an open scene** (the figures ``--json`` prints): the scene was opened and the viewer
  encoded it while the user typed (``Pipeline.prepare``), as it does for every scene it opens;
* **new seed**: the seed changed with the prompt, so the scene is encoded after the prompt.

``--busy K`` measures everything twice, quiet and beside K busy-loop processes
(:mod:`benchmarks.busy`), with each loaded figure's ratio to the quiet one. Budgets (issue 33):
0.5 s to the final grippers and 0.3 s to the first ones, quiet; loaded within 1.5x (K = 1) and
2.5x (K = 2). ``--json`` prints ``{"busy", "viewer_npg_s", "viewer_no_npg_s", "detect_npg_s",
"detect_no_npg_s", "first_grippers_s"}`` (the loaded run's, with ``"quiet"`` holding the quiet run's).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import torch
from threadpoolctl import threadpool_limits

ROOT = Path(__file__).resolve().parents[1]

import viser

from app.clouds.scene_sources import open_source
from app.viewer.result import DetectSettings
from app.viewer.session import ViewerSession
from app.viewer.tab import ViewerTab
from app.viewer.worker import on_worker
from benchmarks.busy import busy
from model.defaults import DEFAULT_OVERSAMPLE
from model.io.checkpoint import save_checkpoint
from model.network.network import LGrasp6DNet
from model.sampling.detector import Detector
from model.threads import apply_process_policy, cores

BUDGET_S = 0.5
FIRST_BUDGET_S = 0.3
LOADED_BUDGET = {1: 1.5, 2: 2.5}
SHIPPED = ROOT / "checkpoints" / "lgrasp6d-minilm.pt"
BASELINE_STEPS = 20  # the DDIM steps every front end ran before issue 33 (now model.defaults.DEFAULT_STEPS)


def _checkpoint(path: str | None) -> tuple[Path, str]:
    if path:
        return Path(path), path
    if SHIPPED.is_file():
        return SHIPPED, "shipped checkpoint"
    torch.manual_seed(0)
    tmp = Path(tempfile.mkdtemp()) / "random.pt"
    save_checkpoint(tmp, LGrasp6DNet(384).state_dict(), {"dim": 384, "T": 200, "schedule": "paper", "width": "normalized"}, "minilm")
    return tmp, "random weights"


def _bare(detector: Detector, points, prompt: str, seed: int, npg: bool) -> float:
    """The baseline on the worker thread: torch and BLAS at their defaults (every core)."""
    def run() -> float:
        torch.set_num_threads(cores())
        with threadpool_limits(cores(), user_api="blas"):
            t0 = time.perf_counter()
            detector.detect(points, prompt, n=64, seed=seed, npg=npg, steps=BASELINE_STEPS)
            return time.perf_counter() - t0
    return on_worker(run)


def measure(session: ViewerSession, detector: Detector, repeats: int) -> dict:
    """Medians per guidance setting: the baseline, first and final grippers on an open scene, final with a new seed."""
    firsts: list[float] = []
    session.subscribe("first", lambda _: firsts.append(time.perf_counter()))
    ids = session.source.scene_ids()
    out = {}
    for npg in (True, False):  # the paper's guided sampling and the plain conditional model
        bare, open_final, open_first, new_seed = [], [], [], []
        for i in range(repeats):
            session.load_scene(ids[i % len(ids)], notify=False)  # the viewer prepares the scene (encoding, proposals)
            on_worker(lambda: None)  # ... and the worker finished it, as it does while the user types
            prompt = session.scene.prompts[0]
            bare.append(_bare(detector, session.scene.points, prompt, 1000 + i, npg))
            t0 = time.perf_counter()
            n_first = len(firsts)
            session.detect(DetectSettings(prompt=prompt, npg=npg, seed=session.last_seed))  # the seed box keeps its value
            session.wait()
            open_final.append(time.perf_counter() - t0)
            if len(firsts) > n_first:
                open_first.append(firsts[-1] - t0)
            t0 = time.perf_counter()
            session.detect(DetectSettings(prompt=prompt, seed=100 + 10 * npg + i, npg=npg))  # a new seed: encoded now
            session.wait()
            new_seed.append(time.perf_counter() - t0)
        out[npg] = {"bare": statistics.median(bare), "final": statistics.median(open_final),
                    "first": statistics.median(open_first) if open_first else float("nan"),
                    "new_seed": statistics.median(new_seed)}
    threads = session.result.delivery.threads if session.result is not None else 0
    out["threads"] = threads
    return out


def table(run: dict, label: str, quiet: dict | None = None, k_busy: int = 0) -> None:
    print(f"\n{label}: torch threads {run['threads']} (the policy's choice for the last detection)\n")
    print("| path | seconds | ratio to baseline |" + (" ratio to quiet |" if quiet else "") + " budget |")
    print("|---|---|---|" + ("---|" if quiet else "") + "---|")
    for npg in (True, False):
        label_g = "NPG" if npg else "no NPG"
        r = run[npg]
        rows = [(f"baseline: Detector.detect (DDIM-20, {label_g}, 64 grasps, default threads)", r["bare"], "bare", None),
                (f"viewer, {label_g}: prompt on an open scene -> first checked grippers", r["first"], "first", FIRST_BUDGET_S),
                (f"viewer, {label_g}: prompt on an open scene -> delivered grippers (K = {DEFAULT_OVERSAMPLE})", r["final"],
                 "final", BUDGET_S),
                (f"viewer, {label_g}: new seed (scene encoded after the prompt) -> delivered grippers", r["new_seed"],
                 "new_seed", None)]
        for name, v, key, limit in rows:
            ratio_q, budget = "", ""
            if quiet:
                q = v / quiet[npg][key]
                ratio_q = f" {q:.2f} |"
                lim = LOADED_BUDGET.get(k_busy)
                if lim and key != "bare":
                    budget = f"{lim}x {'met' if q <= lim else 'MISSED'}"
            elif limit:
                budget = f"{limit} s {'met' if v <= limit else 'MISSED'}"
            print(f"| {name} | {v:.3f} | {v / r['bare']:.2f} |{ratio_q} {budget} |")


def summary(run: dict, k_busy: int) -> dict:
    return {"busy": k_busy, "viewer_npg_s": round(run[True]["final"], 4), "viewer_no_npg_s": round(run[False]["final"], 4),
            "detect_npg_s": round(run[True]["bare"], 4), "detect_no_npg_s": round(run[False]["bare"], 4),
            "first_grippers_s": round(run[True]["first"], 4)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--checkpoint")
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--busy", type=int, default=0, metavar="K", help="also measure beside K busy-loop processes")
    ap.add_argument("--json", action="store_true", help="print the figures as JSON after the table")
    args = ap.parse_args()
    apply_process_policy()  # as every front end does
    path, what = _checkpoint(args.checkpoint)
    detector = on_worker(Detector.from_checkpoint, path, device="cpu")  # as the viewer does: torch on its one compute thread
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        session = ViewerTab(ViewerSession(server, open_source(ROOT / "scenes"), detector)).session
        prompt = session.scene.prompts[0]
        on_worker(detector.detect, session.scene.points, prompt)  # warm-up (text cache, allocator)
        session.detect(DetectSettings(prompt=prompt))
        session.wait()
        print(f"\nviewer latency, {what}, {cores()} cores, median of {args.repeats} "
              f"(the checkpoint's default: {'NPG' if detector.default_npg else 'no NPG'})")
        quiet = measure(session, detector, args.repeats)
        table(quiet, "quiet")
        loaded = None
        if args.busy:
            with busy(args.busy):
                loaded = measure(session, detector, args.repeats)
            table(loaded, f"beside {args.busy} busy process(es)", quiet, args.busy)
    finally:
        server.stop()
    if args.json:
        out = summary(loaded if loaded else quiet, args.busy)
        if loaded:
            out["quiet"] = summary(quiet, 0)
        print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
