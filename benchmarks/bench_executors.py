"""Dataset jobs on each executor: ``review --init`` scenes per second, in this process, in worker processes and on Ray.

Run: ``python -m benchmarks.bench_executors [--data GA6D_DIR] [--scenes 120]``. Without ``--data``, a ga6d-style
set is made (synth seed 105). Each run imports the set into a fresh store without the model's opinion
(cloud-only doubts), 1 and 2 workers per executor; the baseline, same run, is the local executor (one
process). Every store is checked to hold the same rows as the baseline's (identical results for any
executor and number of workers). Ray starts a local cluster for its runs (its start-up is timed apart).
The last lines put one pass over Grasp-Anything-6D's ~1 M scenes on N workers on paper, from the measured
per-worker rate.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

from annotate.review.ga6d_import import import_dataset
from annotate.review.review_store import ReviewStore
from annotate.synth.synth import synthesize

GA6D_SCENES = 1_000_000


def rows(store: ReviewStore) -> list:
    return [(g.scene, g.obj, g.idx, g.doubt, g.pose.tobytes()) for g in store.grasps()]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--data", help="a Grasp-Anything-6D folder (default: a ga6d-style set made here)")
    p.add_argument("--scenes", type=int, default=120)
    args = p.parse_args(argv)
    runs = [("local", 1), ("processes", 1), ("processes", 2), ("ray", 1), ("ray", 2)]
    try:
        import ray
    except ImportError:
        ray = None
        runs = [r for r in runs if r[0] != "ray"]
        print('no Ray here (pip install -e ".[ray]"): its rows are left out', file=sys.stderr)
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(args.data) if args.data else Path(tmp) / "set"
        if not args.data:
            synthesize(data, args.scenes, 105, workers=2, progress=False, style="ga6d")
        results, base = {}, None
        for executor, workers in runs:
            started = 0.0
            if executor == "ray" and not ray.is_initialized():
                t = time.perf_counter()
                ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
                started = time.perf_counter() - t
            store = ReviewStore(Path(tmp) / f"{executor}-{workers}.sqlite", create=True)
            t = time.perf_counter()
            report = import_dataset(data, store, workers=workers, executor=executor)
            took = time.perf_counter() - t
            same = None if base is None else rows(store) == base
            if base is None:
                base = rows(store)
            results[(executor, workers)] = (report.scenes / took, took, same, started)
        if ray is not None and ray.is_initialized():
            ray.shutdown()
    b = results[("local", 1)][0]
    print(f"\nreview --init (cloud-only doubts), {report.scenes} scenes, 2 cores\n")
    print("| executor | workers | scenes/s | seconds | ratio to local | same rows as local |")
    print("|---|---|---|---|---|---|")
    for (executor, workers), (rate, took, same, started) in results.items():
        note = f" (cluster start {started:.1f} s, not counted)" if started else ""
        print(f"| {executor} | {workers} | {rate:.1f} | {took:.1f}{note} | {rate / b:.2f} | {'—' if same is None else same} |")
    if ("ray", 2) in results and ("processes", 2) in results:
        overhead = results[("processes", 2)][0] / results[("ray", 2)][0] - 1
        print(f"\nRay's overhead against processes at 2 workers: {100 * overhead:+.1f} %")
    per_worker = max(rate / w for (_, w), (rate, *_) in results.items())
    print(f"\nOn paper, one pass over {GA6D_SCENES:,} scenes at {per_worker:.1f} scenes/s a worker (this machine's best):")
    for n in (2, 16, 64, 256):
        print(f"  {n} workers: {GA6D_SCENES / (per_worker * n) / 3600:.1f} h")
    return 0


if __name__ == "__main__":
    sys.exit(main())
