"""Reviewing a Grasp-Anything-6D dataset's own grasps: import speed, and how early the queue brings up planted 6-D errors.

Run: ``python -m benchmarks.bench_review_import [--seed 105] [--scenes 600] [--rate 0.1] [--noise-seed 41]
[--fit --fit-seed 102 --fit-scenes 300 --fit-noise-seed 31] [--work DIR]``.

1. ``synth --style ga6d`` makes the measured set (seed ``--seed``); ``plant-noise`` plants 6-D label errors
   in a copy (``--rate``, ``--noise-seed``), the truth kept;
2. ``review --init`` imports it (cloud-only doubts), with 1 and with 2 worker processes:
   scenes per second, each in a fresh store (the store written by the driver alone, in order);
3. the Annotate panel, in-process, decides the head of the doubt queue and of the scene-by-scene queue in a
   scratch copy of the store: the machine time per decision and the scene switches;
4. the table: per planted kind, the share found in the first 10 % / 25 % of the queue in doubt order,
   scene by scene, and in index order (the baseline, same store), the scene switches a reviewer makes
   in the first 25 % of each order, and the errors the doubts expect against the planted count.

``--fit`` first makes a second set (``--fit-seed``, its own noise seed) and fits the cloud-only doubt model
on it (``annotate/doubt/doubt_weights_cloud.json``); the measured set is never fitted on.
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
from annotate.review.ga6d_import import CLOUD_WEIGHTS, import_dataset
from annotate.review.plant_noise import KINDS, plant_dataset, read_truth
from annotate.review.queue_measure import measure_orders, scene_switches
from annotate.review.review_store import ReviewStore
from annotate.synth.label_noise import PlantedError
from annotate.synth.synth import synthesize

ORDERS = ("doubt", "scene", "index")


def make_set(root: Path, seed: int, scenes: int, rate: float, noise_seed: int) -> Path:
    """The synthetic set (kept in ``root`` between runs) and its planted copy; the planted copy's folder."""
    src, noisy = root / f"ga6d-seed{seed}-n{scenes}", root / f"ga6d-seed{seed}-n{scenes}-p{rate}-s{noise_seed}"
    if not (src / "pc").is_dir():
        synthesize(src, scenes, seed, workers=2, progress=False, style="ga6d")
    if not (noisy / "label_noise.json").is_file():
        plant_dataset(src, noisy, rate, noise_seed)
    return noisy


def imported(noisy: Path, workers: int, name: str) -> tuple[ReviewStore, float]:
    path = noisy / name
    for p in noisy.glob(name + "*"):
        p.unlink()
    store = ReviewStore(path, create=True)
    t0 = time.perf_counter()
    report = import_dataset(noisy, store, with_model=False, workers=workers)
    return store, report.scenes / (time.perf_counter() - t0)


def fit_cloud(store: ReviewStore, noisy: Path, label: str) -> doubt.DoubtModel:
    wrong = {(e.scene, e.object, e.grasp) for e in read_truth(noisy)}
    rows = [g for g in store.grasps() if g.parts]
    parts = {k: np.array([np.nan if g.parts.get(k) is None else g.parts[k] for g in rows], float) for k in rows[0].parts}
    y = np.array([(g.scene, g.obj, g.idx) in wrong for g in rows])
    model = doubt.fit(parts, y, f"{label}: {len(rows)} grasps, {int(y.sum())} planted errors")
    doubt.save(model, CLOUD_WEIGHTS)
    doubt.load.cache_clear()
    return model


def panel_rates(noisy: Path, store: ReviewStore, decisions: int) -> dict:
    """The Annotate panel (in-process viser server) deciding the head of each queue in a scratch copy of ``store``:
    machine time per decision (the next grasp drawn, its scene loaded when it changes) and the scene switches."""
    import statistics

    import viser

    from app.clouds.scene_sources import open_source
    from app.viewer.panels.annotate_panel import ALL_SCENES, SCENE_BY_SCENE
    from app.viewer.session import ViewerSession
    from app.viewer.tab import ViewerTab

    out = {}
    for name, order in (("doubt", ALL_SCENES), ("scene", SCENE_BY_SCENE)):
        server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
        try:
            scratch = store.scratch_copy()
            panel = ViewerTab(ViewerSession(server, open_source(noisy), None), review_store=scratch).annotate
            panel.reviewer.value, panel.order.value = "bench", order
            times, switches, last = [], 0, panel.current.scene
            for _ in range(decisions):
                t = time.perf_counter()
                panel.decide_selected("accepted")
                times.append(time.perf_counter() - t)
                switches += panel.current.scene != last
                last = panel.current.scene
            out[name] = {"decision_s": statistics.median(times), "per_minute": 60 / statistics.mean(times), "switches": switches}
        finally:
            server.stop()
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seed", type=int, default=105, help="synth seed of the measured set (never fitted on)")
    p.add_argument("--scenes", type=int, default=600)
    p.add_argument("--rate", type=float, default=0.1)
    p.add_argument("--noise-seed", type=int, default=41)
    p.add_argument("--fit", action="store_true", help="first fit annotate/doubt/doubt_weights_cloud.json on --fit-seed")
    p.add_argument("--fit-seed", type=int, default=102)
    p.add_argument("--fit-scenes", type=int, default=300)
    p.add_argument("--fit-noise-seed", type=int, default=31)
    p.add_argument("--work", help="keep the synthetic sets here and reuse them (default: a temporary folder)")
    p.add_argument("--json", help="also write the figures to this file")
    p.add_argument("--decisions", type=int, default=150, help="decisions the panel makes in each order (machine time)")
    args = p.parse_args(argv)
    if args.fit and args.fit_seed == args.seed:
        p.error("--fit-seed must differ from --seed: the measured set is never fitted on")
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(args.work or tmp)
        report: dict = {"seed": args.seed, "scenes": args.scenes, "rate": args.rate, "noise_seed": args.noise_seed}
        if args.fit:
            fit_set = make_set(root, args.fit_seed, args.fit_scenes, args.rate, args.fit_noise_seed)
            store, _ = imported(fit_set, 2, "fit.sqlite")
            model = fit_cloud(store, fit_set, f"bench_review_import --fit-seed {args.fit_seed} --fit-scenes "
                                              f"{args.fit_scenes} --rate {args.rate} --fit-noise-seed {args.fit_noise_seed}")
            report["fit"] = {"weights": model.weights, "bias": model.bias, "fitted_on": model.fitted_on}
            print(f"fitted: {model.fitted_on}", file=sys.stderr)
        noisy = make_set(root, args.seed, args.scenes, args.rate, args.noise_seed)
        _, speed1 = imported(noisy, 1, "one.sqlite")
        store, speed2 = imported(noisy, 2, "two.sqlite")
        planted = [PlantedError(e.scene, e.object, e.grasp, e.kind) for e in read_truth(noisy)]
        counts = measure_orders(store, planted, kinds=KINDS, orders=ORDERS)
        switches = {o: scene_switches(store.waiting(by=o), 0.25) for o in ORDERS}
        waiting, expected = store.expected_errors()
        rates = panel_rates(noisy, store, args.decisions)
        if not args.work:
            shutil.rmtree(noisy, ignore_errors=True)

    def pct(n: int, d: int) -> str:
        return f"{100 * n / d:.1f}%" if d else "-"

    head = " | ".join(f"{o}: first 10% | {o}: first 25%" for o in ORDERS)
    lines = [f"| error kind | planted | {head} |", "|---|---|" + "---|" * (2 * len(ORDERS))]
    for kind in (*KINDS, "all"):
        c = counts[kind]
        cells = " | ".join(f"{pct(c.found[f'{o}@0.10'], c.waiting)} | {pct(c.found[f'{o}@0.25'], c.waiting)}" for o in ORDERS)
        lines.append(f"| {kind} | {c.waiting} | {cells} |")
    planted_n = counts["all"].waiting
    lines += ["", f"ga6d-style seed {args.seed}, {args.scenes} scenes, planted rate {args.rate} (noise seed {args.noise_seed}): "
              f"{waiting} grasps wait, {planted_n} planted; the doubts expect {expected:.0f} "
              f"({100 * (expected - planted_n) / max(planted_n, 1):+.1f}%).",
              "scene switches in the first 25% of the queue: " + ", ".join(f"{o} {switches[o]}" for o in ORDERS) + ".",
              f"import without the model's opinion: {speed1:.1f} scenes/s with 1 worker, {speed2:.1f} with 2 "
              f"(ratio {speed2 / speed1:.2f}).",
              f"the Annotate panel deciding the first {args.decisions} grasps (machine time, the next grasp drawn): "
              + ", ".join(f"{o} order {r['decision_s'] * 1000:.0f} ms a decision (median), {r['per_minute']:.0f} a minute, "
                          f"{r['switches']} scene switches" for o, r in rates.items()) + "."]
    print("\n".join(lines))
    if args.json:
        report.update(panel=rates, speed={"1": speed1, "2": speed2}, waiting=waiting, expected=expected, planted=planted_n,
                      switches=switches, kinds={k: {"planted": c.waiting, "found": dict(c.found)} for k, c in counts.items()})
        Path(args.json).write_text(json.dumps(report, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
