"""The doubt-ordered review queue against today's order, on noisy synthetic 2D labels with known errors.

Run: ``python -m benchmarks.bench_review_queue [--seed 41] [--scenes 24] [--noise 0.1] [--fit --fit-seed 31]``.

1. ``synth --grasp-anything-2d --label-noise P`` makes the set (seed ``--seed``); ``lift`` fills a
   review store with every grasp's doubt, the shipped checkpoint's opinion included;
2. the table: per planted error kind, how many the filters already reject, how many wait for a
   person, and the share of those found in the first 10 % / 25 % of the queue in doubt order and
   in the order the panel used before (scene, object, index: the baseline, same run);
3. a simulated reviewer decides the first 25 % of the queue, then "accepts the rest of this
   object" only where the estimated errors left are below 1 %: how many planted errors that exports.

``--fit`` first makes a second set with ``--fit-seed`` and fits the doubt model's weights on it
(``annotate/doubt/doubt_weights.json``); the measured seed is never used for fitting.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from annotate.doubt import doubt
from annotate.synth.label_noise import KINDS, read_truth
from annotate.lift_job import lift_dataset
from annotate.doubt.model_opinion import OpinionSource
from annotate.review.queue_measure import measure_orders, simulate_review
from annotate.review.review_store import AUTO_OK, ReviewStore
from annotate.synth.synth import synthesize
from model.errors import LGrasp6DError
from model.sampling.default_checkpoint import resolve_checkpoint


def make_set(root: Path, seed: int, scenes: int, noise: float, workers: int, opinion) -> tuple[ReviewStore, list, dict]:
    src, out = root / f"2d-seed{seed}-n{scenes}-p{noise}", root / f"lifted-seed{seed}"
    shutil.rmtree(out, ignore_errors=True)
    t0 = time.perf_counter()
    if not (src / "label_noise.json").is_file():  # a --work folder keeps the synthetic set between runs
        synthesize(src, scenes, seed, workers=workers, with_2d=True, progress=False, label_noise=noise)
    t1 = time.perf_counter()
    lift_dataset(src, out, progress=False, opinion=opinion, workers=workers)
    t2 = time.perf_counter()
    return ReviewStore(out / "review.sqlite"), read_truth(src), {"synth_s": t1 - t0, "lift_s": t2 - t1}


def fit_weights(store: ReviewStore, planted: list, seed: int, scenes: int, noise: float) -> doubt.DoubtModel:
    wrong = {(e.scene, e.object, e.row) for e in planted}
    rows = [g for g in store.grasps() if g.status == AUTO_OK and g.parts]
    parts = {k: np.array([g.parts[k] for g in rows], float) for k in rows[0].parts}
    y = np.array([(g.scene, g.obj, g.idx) in wrong for g in rows])
    model = doubt.fit(parts, y, f"bench_review_queue --fit-seed {seed} --scenes {scenes} --noise {noise}: "
                                f"{len(rows)} grasps, {int(y.sum())} planted errors")
    doubt.save(model)
    doubt.load.cache_clear()
    return model


def table(counts: dict) -> list[str]:
    def pct(n: int, d: int) -> str:
        return f"{100 * n / d:.0f}%" if d else "-"

    lines = ["| error kind | planted | rejected by the filters | left for review | doubt: first 10% | doubt: first 25% "
             "| index order: first 10% | index order: first 25% |", "|---|---|---|---|---|---|---|---|"]
    for kind in (*KINDS, "all"):
        c = counts[kind]
        f = c.found
        lines.append(f"| {kind} | {c.planted} | {c.filter_rejected} | {c.waiting} | {pct(f['doubt@0.10'], c.waiting)} | "
                     f"{pct(f['doubt@0.25'], c.waiting)} | {pct(f['index@0.10'], c.waiting)} | {pct(f['index@0.25'], c.waiting)} |")
    return lines


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seed", type=int, default=41, help="seed of the measured set (never fitted on)")
    p.add_argument("--scenes", type=int, default=24)
    p.add_argument("--noise", type=float, default=0.1)
    p.add_argument("--fit", action="store_true", help="first fit annotate/doubt/doubt_weights.json on --fit-seed")
    p.add_argument("--fit-seed", type=int, default=31)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--checkpoint", help="detector for the model's opinion (default: the shipped one)")
    p.add_argument("--no-model", action="store_true", help="doubt from the cloud's parts only")
    p.add_argument("--json", help="also write the figures to this file")
    p.add_argument("--work", help="keep the synthetic sets here and reuse them (default: a temporary folder)")
    args = p.parse_args(argv)
    if args.fit and args.fit_seed == args.seed:
        p.error("--fit-seed must differ from --seed: the measured set is never fitted on")
    opinion = None
    if not args.no_model:
        try:
            opinion = OpinionSource(str(resolve_checkpoint(args.checkpoint)), "cpu")
        except LGrasp6DError as why:
            print(f"no model opinion: {why}", file=sys.stderr)
    report: dict = {"seed": args.seed, "scenes": args.scenes, "noise": args.noise, "model": opinion is not None}
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(args.work or tmp)
        if args.fit:
            store, planted, times = make_set(root, args.fit_seed, args.scenes, args.noise, args.workers, opinion)
            model = fit_weights(store, planted, args.fit_seed, args.scenes, args.noise)
            report["fit"] = {"seed": args.fit_seed, **times, "weights": model.weights, "bias": model.bias}
            print(f"fitted on seed {args.fit_seed}: {model.fitted_on}", file=sys.stderr)
        store, planted, times = make_set(root, args.seed, args.scenes, args.noise, args.workers, opinion)
        grasps = store.grasps()
        counts = measure_orders(store, planted)
        sim = simulate_review(store, planted)
        queue_len = sum(g.status == AUTO_OK for g in grasps)
        expected = sum(g.doubt or 0.0 for g in grasps if g.status == AUTO_OK)
    lines = table(counts)
    lines.append("")
    lines.append(f"seed {args.seed}, {args.scenes} scenes, label noise {args.noise}: {len(grasps)} lifted grasps, "
                 f"{queue_len} left for review (queue), {counts['all'].waiting} of them planted errors; the doubts "
                 f"expect {expected:.1f}. Synth {times['synth_s']:.0f} s, lift with doubts {times['lift_s']:.0f} s.")
    lines.append(f"review the first 25% ({sim.decided} grasps), accept the rest where < 1% errors are expected: "
                 f"{sim.objects_accepted} objects ({sim.accepted_rest} grasps) accepted, {sim.objects_left} objects "
                 f"({sim.left_waiting} grasps) left waiting; planted errors exported: {sim.planted_exported}")
    print("\n".join(lines))
    if args.json:
        report.update(times=times, queue=queue_len, expected_errors=expected, simulation=sim.__dict__,
                      kinds={k: {"planted": c.planted, "filter_rejected": c.filter_rejected, "waiting": c.waiting,
                                 "found": dict(c.found)} for k, c in counts.items()})
        Path(args.json).write_text(json.dumps(report, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
