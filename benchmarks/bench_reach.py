"""Reachability speed: one pink IK check (pre-grasp + grasp) per grasp on this CPU.

Run: ``python -m benchmarks.bench_reach [--grasps 64]``. Grasps: ground-truth grasps of the demo
scenes, seen through the default base pose (a mix of reachable and unreachable). Baseline in the
same run: the same solves with pink's defaults for streaming control (dt = 0.01 s, velocity and
configuration limits, 300 iterations). Budget (DESIGN.md): 20 ms per reachability solve.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import pink
import pinocchio as pin

ROOT = Path(__file__).resolve().parents[1]

from app.ik.base_pose import DEFAULT_T_BASE_CAMERA
from app.ik.reachability import POSITION_TOL, ORIENTATION_TOL_DEG, Solver, pre_grasp, reach_one
from app.ik.robot import load_robot
from model.io.ga6d_io import Dataset

BUDGET_MS = 20.0


def _baseline(robot, target: np.ndarray, max_iter: int = 300) -> bool:
    """pink as a streaming controller would run it: dt = 0.01, default (velocity + configuration) limits."""
    data = robot.model.createData()
    ok = True
    q = robot.home
    for T in (pre_grasp(target), target):
        cfg = pink.Configuration(robot.model, data, q)
        task = pink.FrameTask(robot.tool_frame, position_cost=1.0, orientation_cost=1.0, lm_damping=1e-2)
        task.set_target(pin.SE3(T))
        posture = pink.PostureTask(cost=1e-3)
        posture.set_target(robot.home)
        done = False
        for _ in range(max_iter):
            v = pink.solve_ik(cfg, [task, posture], 0.01, solver="daqp")
            cfg.integrate_inplace(v, 0.01)
            e = task.compute_error(cfg)
            if np.linalg.norm(e[:3]) < POSITION_TOL and np.degrees(np.linalg.norm(e[3:])) < ORIENTATION_TOL_DEG:
                done = True
                break
        ok &= done
        q = cfg.q.copy()
    return ok


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grasps", type=int, default=64)
    args = ap.parse_args()
    ds = Dataset(ROOT / "scenes")
    rng = np.random.default_rng(0)
    poses = np.concatenate([g.poses for sid in ds.scene_ids()[:3] for g in ds.load_scene(sid).grasps.values()])
    poses = poses[rng.choice(len(poses), args.grasps, replace=False)]
    base = np.einsum("ij,njk->nik", DEFAULT_T_BASE_CAMERA, poses)
    robot = load_robot()
    solver = Solver(robot)
    ours, reached = [], 0
    for T in base:
        t0 = time.perf_counter()
        reached += reach_one(solver, T, rng).reachable
        ours.append(time.perf_counter() - t0)
    base_times, base_reached = [], 0
    for T in base[: max(8, args.grasps // 4)]:
        t0 = time.perf_counter()
        base_reached += _baseline(robot, T)
        base_times.append(time.perf_counter() - t0)
    o, b = statistics.median(ours) * 1e3, statistics.median(base_times) * 1e3
    print(f"\nreachability, KUKA iiwa 14, {args.grasps} demo-scene grasps through the default base pose\n")
    print("| solver | median ms per grasp | mean ms | reachable | ratio to baseline |")
    print("|---|---|---|---|---|")
    print(f"| baseline: pink dt = 0.01, velocity + configuration limits (first {len(base_times)}) | {b:.1f} | "
          f"{statistics.mean(base_times) * 1e3:.1f} | {base_reached}/{len(base_times)} | 1.00 |")
    print(f"| ours: dt = 1, configuration limits, plateau stop, 3 restarts | {o:.1f} | {statistics.mean(ours) * 1e3:.1f} | "
          f"{reached}/{len(ours)} | {o / b:.3f} |")
    print(f"\nbudget {BUDGET_MS:.0f} ms per solve: {'met' if o <= BUDGET_MS else 'MISSED'} (median)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
