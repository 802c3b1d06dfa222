"""Collision test of 64 grippers against an 8192-point scene: ours vs trimesh's ``contains``.

Run: ``python -m benchmarks.bench_collision``. Uses a real sample cloud from ../shared when
present, else a synthetic one. Both sides answer the same question (which points are inside
each gripper marker); the table also reports how often they agree.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation
from trimesh.ray.ray_triangle import RayMeshIntersector


from model.geometry.gripper import gripper_collides, gripper_mesh, points_in_gripper

SAMPLES = Path(__file__).resolve().parents[2] / "shared" / "fixtures" / "grasp-anything-6d" / "pc"


def _scene(rng: np.random.Generator) -> tuple[np.ndarray, str]:
    files = sorted(SAMPLES.glob("*.npy")) if SAMPLES.is_dir() else []
    if files:
        return np.load(files[0])[:, :3], f"real sample {files[0].name[:12]}…"
    xy = rng.uniform(-0.3, 0.3, (8192, 2))
    return np.c_[xy, 0.7 + 0.05 * rng.normal(size=8192)], "synthetic plane"


def _grippers(points: np.ndarray, rng: np.random.Generator, m: int = 64) -> tuple[np.ndarray, np.ndarray]:
    poses = np.tile(np.eye(4), (m, 1, 1))
    poses[:, :3, :3] = Rotation.random(m, random_state=0).as_matrix()
    poses[:, :3, 3] = points[rng.integers(0, len(points), m)] - 0.16 * poses[:, :3, 2]
    return poses, rng.uniform(0.03, 0.2, m)


def _best_of(fn, repeat: int) -> float:
    best = np.inf
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


def main() -> None:
    rng = np.random.default_rng(0)
    points, source = _scene(rng)
    poses, widths = _grippers(points, rng)
    meshes = [gripper_mesh(w, p) for p, w in zip(poses, widths)]

    def trimesh_contains():
        return np.stack([mesh.contains(points) for mesh in meshes])

    triangle = [RayMeshIntersector(mesh) for mesh in meshes]

    def trimesh_contains_float64_rays():
        return np.stack([ray.contains_points(points) for ray in triangle])

    ours = points_in_gripper(points, poses, widths)
    theirs = trimesh_contains()
    t_ref = _best_of(trimesh_contains, 3)
    t_tri = _best_of(trimesh_contains_float64_rays, 2)
    t_ours = _best_of(lambda: points_in_gripper(points, poses, widths), 20)
    t_any = _best_of(lambda: gripper_collides(points, poses, widths), 20)
    print(f"64 grippers x {len(points)} points ({source}); trimesh's default ray backend: {type(meshes[0].ray).__module__}")
    print(f"{'method':<38}{'time (ms)':>12}{'speed-up':>10}")
    print(f"{'trimesh Trimesh.contains (baseline)':<38}{t_ref * 1e3:>12.1f}{1.0:>10.1f}")
    print(f"{'trimesh contains, ray_triangle backend':<38}{t_tri * 1e3:>12.1f}{t_ref / t_tri:>10.2f}")
    print(f"{'points_in_gripper (M, P) mask':<38}{t_ours * 1e3:>12.2f}{t_ref / t_ours:>10.0f}")
    print(f"{'gripper_collides (M,) flags':<38}{t_any * 1e3:>12.2f}{t_ref / t_any:>10.0f}")
    print(f"agreement on {ours.size} point-gripper pairs: {(ours == theirs).mean() * 100:.4f} % "
          f"({int((ours != theirs).sum())} differ; inside: ours {int(ours.sum())}, trimesh {int(theirs.sum())})")


if __name__ == "__main__":
    main()
