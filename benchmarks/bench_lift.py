"""Lifting speed: scenes per second per core, and the collision filter's cost per grasp.

Run: ``python -m benchmarks.bench_lift [--src GA2D_DIR] [--scenes 4]``. Without ``--src`` it
first generates ``--scenes`` synthetic scenes with the 2D layout (not timed). No depth model:
depth maps come from the files. Baselines in the same run: one worker for the lifting rate, and
the foundation's vectorised marker test for the python-fcl collision filter.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


from annotate.lift.ga2d_io import GA2DDataset
from model.geometry.collider import SceneCollider
from annotate.lift.lift import lift_geometry
from annotate.lift_job import lift_dataset
from annotate.synth.synth import synthesize
from model.geometry.gripper import points_in_gripper


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--src")
    ap.add_argument("--scenes", type=int, default=4)
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp())
    src = Path(args.src) if args.src else tmp / "ga2d"
    if not args.src:
        synthesize(src, args.scenes, seed=11, workers=2, with_2d=True, progress=False)
    n = len(GA2DDataset(src).scene_ids())
    rates = {}
    for workers in (1, 2):
        t0 = time.perf_counter()
        report = lift_dataset(src, tmp / f"out{workers}", workers=workers, progress=False)
        rates[workers] = len(report.lifted) / (time.perf_counter() - t0)

    ds = GA2DDataset(src)
    fcl_s = vec_s = 0.0
    grasps = 0
    for sid in ds.scene_ids():
        s = ds.load_scene(sid)
        lifted = lift_geometry(sid, s.image, s.depth, s.masks, s.rects, s.prompts)
        collider = SceneCollider(lifted.points)
        for obj in lifted.objects.values():
            ok = np.isfinite(obj.widths)
            poses, widths = obj.poses[ok], obj.widths[ok]
            t0 = time.perf_counter()
            collider.collides(poses, widths)
            fcl_s += time.perf_counter() - t0
            t0 = time.perf_counter()
            points_in_gripper(lifted.points[:, :3], poses, widths, rule="union").any(1)
            vec_s += time.perf_counter() - t0
            grasps += len(widths)

    print(f"\nlifting {n} scenes ({'synthetic' if not args.src else src}), no depth model\n")
    print("| measure | value | ratio to baseline |")
    print("|---|---|---|")
    print(f"| baseline: 1 worker | {rates[1]:.2f} scenes/s | 1.00 |")
    print(f"| 2 workers | {rates[2]:.2f} scenes/s ({rates[2] / 2:.2f} per core) | {rates[2] / rates[1]:.2f} |")
    print(f"| baseline: vectorised marker test, per grasp | {vec_s / grasps * 1e3:.3f} ms | 1.00 |")
    print(f"| python-fcl collision filter, per grasp | {fcl_s / grasps * 1e3:.3f} ms | {fcl_s / vec_s:.2f} |")
    print(f"\n({grasps} grasps)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
