"""The detection pipeline's stages against plain sampling, for several K (candidates per returned grasp), quiet or beside other load.

Run: ``python -m benchmarks.bench_pipeline [--checkpoint CKPT] [--repeats N] [--busy K] [--json]``. Uses the
shipped checkpoint and the demo scenes. The baseline, measured in the same run, is the plain
``Detector.detect`` of 64 grasps with its scene encoding, at torch's default threads and numpy's
default BLAS threads (what every front end returned before the pipeline and its thread policy).
Two pipeline cases: the first prompt on a scene (its encoding is made) and a further prompt on a
scene already shown (its encoding is kept). ``--busy K`` measures everything twice, quiet and then
beside K busy-loop processes (:mod:`benchmarks.busy`), and gives each loaded figure's ratio to the
quiet one. Budgets (issue 33): a further prompt within 0.2 s median; loaded, within 1.5x (K = 1)
and 2.5x (K = 2) of quiet. ``--json`` prints ``{"busy", "first_prompt_s", "further_prompt_s", "K"}``
(the loaded run's, with ``"quiet"`` holding the same for the quiet run) after the table.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import torch
from threadpoolctl import threadpool_limits

ROOT = Path(__file__).resolve().parents[1]

from benchmarks.busy import busy
from model.defaults import DEFAULT_OVERSAMPLE, DEFAULT_STEPS
from model.io.ga6d_io import Dataset
from model.sampling.detector import Detector
from model.sampling.pipeline import Pipeline
from model.sampling.plan import DetectRequest
from model.threads import apply_process_policy, cores

FURTHER_BUDGET_S = 0.2
LOADED_BUDGET = {1: 1.5, 2: 2.5}  # x the quiet figure
SHIPPED = ROOT / "checkpoints" / "lgrasp6d-minilm.pt"
BASELINE_STEPS = 20  # the DDIM steps every front end ran before issue 33 (now model.defaults.DEFAULT_STEPS)
STAGES = ("encode", "ground", "sample", "check", "repair", "score", "total")


def measure(detector: Detector, jobs: list, ks: list[int], repeats: int) -> dict:
    """Medians: the bare detection (torch and BLAS at their defaults), then per K the pipeline's stages, first and further prompt."""
    base, threads = [], []
    first: dict[int, list[dict]] = {k: [] for k in ks}
    further: dict[int, list[dict]] = {k: [] for k in ks}
    for rep in range(repeats):
        for points, prompts in jobs:
            torch.set_num_threads(cores())
            with threadpool_limits(cores(), user_api="blas"):
                t0 = time.perf_counter()
                detector.detect(points, prompts[0], n=64, seed=rep, steps=BASELINE_STEPS)
                base.append(time.perf_counter() - t0)
            for k in ks:
                pipe = Pipeline(detector)  # an empty encoding cache: the first prompt encodes
                for j, prompt in enumerate(prompts):
                    out = pipe.run(points, DetectRequest(prompt, oversample=k, seed=rep))
                    (first if j == 0 else further)[k].append(out.timings)
                    threads.append(out.threads)
    med = lambda rows: {s: statistics.median(r.get(s, 0.0) for r in rows) for s in STAGES}  # noqa: E731
    return {"base": statistics.median(base), "first": {k: med(first[k]) for k in ks},
            "further": {k: med(further[k]) for k in ks}, "threads": sorted(set(threads)), "n": len(base)}


def table(run: dict, ks: list[int], label: str, quiet: dict | None = None, k_busy: int = 0) -> None:
    print(f"\n{label}: torch threads the policy chose {run['threads']}, medians over {run['n']} detections\n")
    print("| path | K | " + " | ".join(f"{s} s" for s in STAGES) + " | ratio to baseline |"
          + (" ratio to quiet |" if quiet else "") + " budget |")
    print("|---|---|" + "---|" * (len(STAGES) + 2 + bool(quiet)))
    b = run["base"]
    q = f" {b / quiet['base']:.2f} |" if quiet else ""
    print("| baseline: Detector.detect, 64 samples, DDIM-20, default threads | — | " + " | ".join("" for _ in STAGES[:-1])
          + f" | {b:.3f} | 1.00 |{q} |")
    for k in ks:
        for name, case in (("first prompt on a scene", "first"), ("further prompt, encoding kept", "further")):
            med = run[case][k]
            budget, ratio_q = "", ""
            if quiet:
                r = med["total"] / quiet[case][k]["total"]
                ratio_q = f" {r:.2f} |"
                limit = LOADED_BUDGET.get(k_busy)
                if limit:
                    budget = f"{limit}x {'met' if r <= limit else 'MISSED'}"
            elif case == "further":
                budget = f"{FURTHER_BUDGET_S} s {'met' if med['total'] <= FURTHER_BUDGET_S else 'MISSED'}"
            print(f"| pipeline, {name} | {k} | " + " | ".join(f"{med[s]:.3f}" for s in STAGES)
                  + f" | {med['total'] / b:.2f} |{ratio_q} {budget} |")


def summary(run: dict, k: int, k_busy: int) -> dict:
    return {"busy": k_busy, "first_prompt_s": round(run["first"][k]["total"], 4),
            "further_prompt_s": round(run["further"][k]["total"], 4), "K": k}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--checkpoint", default=str(SHIPPED))
    ap.add_argument("--repeats", type=int, default=3, help="rounds over the demo scenes' prompts")
    ap.add_argument("--k", type=int, action="append", help="K values (default 1, 2 and the default K)")
    ap.add_argument("--busy", type=int, default=0, metavar="K", help="also measure beside K busy-loop processes")
    ap.add_argument("--json", action="store_true", help="print the default K's figures as JSON after the table")
    args = ap.parse_args()
    apply_process_policy()  # as every front end does
    ks = args.k or sorted({1, 2, DEFAULT_OVERSAMPLE})
    detector = Detector.from_checkpoint(args.checkpoint, device="cpu")
    ds = Dataset(ROOT / "scenes")
    jobs = [(ds.load_points(s), ds.load_prompts(s)) for s in ds.scene_ids()[:4]]
    Pipeline(detector).run(jobs[0][0], DetectRequest(jobs[0][1][0]))  # warm-up: text cache, allocator, the policy applied
    print(f"\ndetection pipeline stages, {Path(args.checkpoint).name}, 64 grasps returned, DDIM-{DEFAULT_STEPS}, checkpoint's default "
          f"guidance, {cores()} cores")
    quiet = measure(detector, jobs, ks, args.repeats)
    table(quiet, ks, "quiet")
    loaded = None
    if args.busy:
        with busy(args.busy):
            loaded = measure(detector, jobs, ks, args.repeats)
        table(loaded, ks, f"beside {args.busy} busy process(es)", quiet, args.busy)
    if args.json:
        k = DEFAULT_OVERSAMPLE if DEFAULT_OVERSAMPLE in ks else ks[-1]
        out = summary(loaded if loaded else quiet, k, args.busy)
        if loaded:
            out["quiet"] = summary(quiet, k, 0)
        print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
