"""The review queue at dataset scale: a store of a million grasps opens in the Annotate panel, and a decision's turnaround.

Run: ``python -m benchmarks.bench_review_scale [--grasps 1000000] [--work DIR]``. Generates a Grasp-Anything-6D
folder of small scenes (512 points, 4 objects of 50 grasps each) and its review store, every grasp with a doubt,
then times, in-process on a real viser server (no browser): the panel opening on the store (the viewer's tab
built, the queue's head read, the most doubtful grasp's scene loaded and the grasp drawn), and decisions
(accept, next grasp drawn) in the doubt order and scene by scene, with the scene switches each made. The
baseline, same run: the same on a store of 10,000 grasps. Target (issue 34): under 2 s to open at 1 M.
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import viser

from annotate.doubt.doubt import Doubt
from annotate.review.review_store import ReviewStore, doubt_rows
from app.clouds.scene_sources import open_source
from app.viewer.panels.annotate_panel import ALL_SCENES, SCENE_BY_SCENE
from app.viewer.session import ViewerSession
from app.viewer.tab import ViewerTab
from model.io import ga6d_io

OBJECTS, PER_OBJECT, POINTS = 4, 50, 512
BUDGET_S = 2.0


def make(root: Path, grasps: int, seed: int = 0) -> Path:
    """A folder of ``grasps / 200`` scenes and its store ``review.sqlite`` (kept in ``root`` between runs)."""
    scenes = max(1, grasps // (OBJECTS * PER_OBJECT))
    folder = root / f"scale-{scenes * OBJECTS * PER_OBJECT}"
    if (folder / "review.sqlite").is_file():
        return folder
    shutil.rmtree(folder, ignore_errors=True)
    rng = np.random.default_rng(seed)
    store = ReviewStore(folder / "review.sqlite", create=True)
    for s in range(scenes):
        sid = f"scale-{s:07d}"
        xyz = rng.uniform([-0.3, -0.2, 0.6], [0.3, 0.2, 0.9], (POINTS, 3))
        ga6d_io.write_points(folder, sid, np.column_stack([xyz, rng.uniform(0, 1, (POINTS, 3))]))
        for o in range(OBJECTS):
            ga6d_io.write_mask(folder, sid, o, (np.arange(POINTS) % OBJECTS) == o)
        ga6d_io.write_prompts(folder, sid, [f"grasp object {o}" for o in range(OBJECTS)])
        objects = []
        for o in range(OBJECTS):
            poses = np.tile(np.eye(4), (PER_OBJECT, 1, 1))
            poses[:, :3, 3] = xyz[rng.integers(0, POINTS, PER_OBJECT)] - [0, 0, 0.15]
            doubts = [Doubt(float(d), {"held": 10.0}, ["a reason"]) for d in rng.beta(0.5, 4.0, PER_OBJECT)]
            objects.append((o, poses, np.full(PER_OBJECT, 0.05), [None] * PER_OBJECT, doubt_rows(doubts)))
        store.put_objects(sid, objects)
    store.close()
    return folder


def measure(folder: Path, decisions: int) -> dict:
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        t0 = time.perf_counter()
        store = ReviewStore(folder / "review.sqlite")
        tab = ViewerTab(ViewerSession(server, open_source(folder), None), review_store=store)
        panel = tab.annotate
        opened = (panel.shown_at or time.perf_counter()) - t0
        out = {"open_s": opened, "grasps": store.progress()["total"]}
        panel.reviewer.value = "bench"
        for order in (ALL_SCENES, SCENE_BY_SCENE):
            panel.order.value = order
            times, switches, last = [], 0, panel.current.scene if panel.current else None
            for _ in range(decisions):
                t = time.perf_counter()
                panel.decide_selected("accepted")
                times.append(time.perf_counter() - t)
                now = panel.current.scene if panel.current else None
                switches += now != last
                last = now
            out[order] = {"decision_s": statistics.median(times), "per_minute": 60 / statistics.mean(times),
                          "switches": switches}
        return out
    finally:
        server.stop()


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--grasps", type=int, default=1_000_000)
    p.add_argument("--decisions", type=int, default=100, help="decisions timed in each order")
    p.add_argument("--work", help="keep the generated folders here (default: a temporary folder)")
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(args.work or tmp)
        t = time.perf_counter()
        small, big = make(root, 10_000), make(root, args.grasps)
        print(f"generated in {time.perf_counter() - t:.0f} s", file=sys.stderr)
        runs = {"baseline": measure(small, args.decisions), "large": measure(big, args.decisions)}
    print(f"\nAnnotate panel on a review store, in-process viser server, {args.decisions} decisions per order\n")
    print("| store | grasps | open s | ratio | doubt order: s a decision | decisions/min | scene switches "
          "| scene by scene: s a decision | decisions/min | scene switches | budget |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    base = runs["baseline"]["open_s"]
    for name, r in runs.items():
        a, b = r[ALL_SCENES], r[SCENE_BY_SCENE]
        budget = f"{BUDGET_S} s {'met' if r['open_s'] <= BUDGET_S else 'MISSED'}" if name == "large" else ""
        print(f"| {name} | {r['grasps']:,} | {r['open_s']:.3f} | {r['open_s'] / base:.2f} | {a['decision_s']:.3f} | "
              f"{a['per_minute']:.0f} | {a['switches']} | {b['decision_s']:.3f} | {b['per_minute']:.0f} | {b['switches']} | {budget} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
