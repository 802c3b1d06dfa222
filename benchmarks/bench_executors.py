"""Dataset jobs on each executor: scenes per second, in this process, in worker processes and on Ray.

Run: ``python -m benchmarks.bench_executors [--job import|lift] [--data DIR] [--scenes N]``.

* ``--job import`` (default): ``review --init`` of a ga6d-style set (synth seed 105 without ``--data``) into a fresh
  store without the model's opinion (cloud-only doubts).
* ``--job lift``: ``lgrasp6d lift`` of a Grasp-Anything 2D set (synth seed 11 with the 2D layout without ``--data``)
  with the shipped checkpoint's opinion in the doubts (``--no-model`` leaves it out): each worker loads the model.

1 and 2 workers per executor; the baseline, same run, is the local executor (one process). Every result is checked
to be the baseline's (the same store rows, and for a lift the same files): identical results for any executor and
number of workers. Ray starts a local cluster for its runs (its start-up is timed apart).
The last lines put one pass over Grasp-Anything-6D's ~1 M scenes on N workers on paper, from the measured
per-worker rate.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

from annotate.doubt.model_opinion import OpinionSource
from annotate.lift_job import lift_dataset
from annotate.review.ga6d_import import import_dataset
from annotate.review.review_store import ReviewStore
from annotate.synth.synth import synthesize
from model.sampling.default_checkpoint import resolve_checkpoint

GA6D_SCENES = 1_000_000


def rows(store: ReviewStore) -> list:
    return [(g.scene, g.obj, g.idx, g.doubt, g.pose.tobytes()) for g in store.grasps()]


def run_import(data: Path, out: Path, executor: str, workers: int) -> tuple[int, object]:
    """``review --init`` into a fresh store: (scenes, what must be the same for any executor)."""
    store = ReviewStore(out.with_suffix(".sqlite"), create=True)
    report = import_dataset(data, store, workers=workers, executor=executor)
    return report.scenes, rows(store)


def run_lift(data: Path, out: Path, executor: str, workers: int, opinion: OpinionSource | None) -> tuple[int, object]:
    """``lgrasp6d lift`` into a fresh folder: (scenes, its files' bytes and its store's rows)."""
    report = lift_dataset(data, out, workers=workers, executor=executor, progress=False, opinion=opinion)
    files = {str(f.relative_to(out)): f.read_bytes() for f in sorted(out.rglob("*.npy"))}
    return len(report.lifted), (files, rows(ReviewStore(out / "review.sqlite")))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--job", choices=("import", "lift"), default="import")
    p.add_argument("--data", help="a Grasp-Anything-6D folder for import, a Grasp-Anything 2D one with depth for lift "
                   "(default: a synthetic set made here)")
    p.add_argument("--scenes", type=int, help="scenes of the synthetic set (default 120 for import, 12 for lift)")
    p.add_argument("--no-model", action="store_true", help="lift without the model's opinion in the doubts")
    args = p.parse_args(argv)
    scenes = args.scenes or (120 if args.job == "import" else 12)
    opinion = None if args.job == "import" or args.no_model else OpinionSource(str(resolve_checkpoint(None)), "cpu")
    runs = [("local", 1), ("processes", 1), ("processes", 2), ("ray", 1), ("ray", 2)]
    try:
        import ray
    except ImportError:
        ray = None
        runs = [r for r in runs if r[0] != "ray"]
        print('no Ray here (pip install -e ".[ray]"): its rows are left out', file=sys.stderr)
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(args.data) if args.data else Path(tmp) / "set"
        if not args.data and args.job == "import":
            synthesize(data, scenes, 105, workers=2, progress=False, style="ga6d")
        elif not args.data:
            synthesize(data, scenes, 11, workers=2, progress=False, with_2d=True)
        results, base = {}, None
        for executor, workers in runs:
            started = 0.0
            if executor == "ray" and not ray.is_initialized():
                t = time.perf_counter()
                ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
                started = time.perf_counter() - t
            out = Path(tmp) / f"{executor}-{workers}"
            t = time.perf_counter()
            n, result = (run_import(data, out, executor, workers) if args.job == "import"
                         else run_lift(data, out, executor, workers, opinion))
            took = time.perf_counter() - t
            same = None if base is None else result == base
            if base is None:
                base = result
            results[(executor, workers)] = (n / took, took, same, started)
        if ray is not None and ray.is_initialized():
            ray.shutdown()
    b = results[("local", 1)][0]
    what = ("review --init (cloud-only doubts)" if args.job == "import"
            else f"lift ({'cloud-only doubts' if opinion is None else 'doubts with the model opinion'})")
    print(f"\n{what}, {n} scenes, 2 cores\n")
    print("| executor | workers | scenes/s | seconds | ratio to local | same rows as local |")
    print("|---|---|---|---|---|---|")
    for (executor, workers), (rate, took, same, started) in results.items():
        note = f" (cluster start {started:.1f} s, not counted)" if started else ""
        print(f"| {executor} | {workers} | {rate:.1f} | {took:.1f}{note} | {rate / b:.2f} | {'—' if same is None else same} |")
    if ("ray", 2) in results and ("processes", 2) in results:
        overhead = results[("processes", 2)][0] / results[("ray", 2)][0] - 1
        print(f"\nRay's overhead against processes at 2 workers: {100 * overhead:+.1f} %")
    pools = {k: v for k, v in results.items() if k[0] != "local"} or results  # local takes every core: not one worker
    per_worker = max(rate / w for (_, w), (rate, *_) in pools.items())
    print(f"\nOn paper, one pass over {GA6D_SCENES:,} scenes at {per_worker:.2f} scenes/s a worker (this machine's best "
          "worker rate):")
    for n in (2, 16, 64, 256):
        print(f"  {n} workers: {GA6D_SCENES / (per_worker * n) / 3600:.1f} h")
    return 0


if __name__ == "__main__":
    sys.exit(main())
