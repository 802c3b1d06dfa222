"""Lift one Grasp-Anything 2D scene to 6-DoF: point cloud, 3D masks and grasp poses (paper §3).

Pure functions of arrays; :mod:`annotate.lift_job` reads and writes the files. The geometry is
the one convention of :mod:`annotate.lift.lift_convention` (55° camera, principal point at the image
centre, palm 0.176 m in front of the surface along the viewing ray).

* **Point cloud**: every pixel with a valid depth is back-projected through its centre; a fixed
  random subset of 8192 (seeded by the scene id) is kept, with the image colour.
* **3D masks**: a point belongs to object ``i`` when its pixel is in the 2D mask ``i``.
* **Grasp centre**: the rectangle centre's depth is the bilinear interpolation of the four
  neighbouring pixel centres' depths, using only neighbours inside the object's mask (weights
  renormalised) so an edge pixel of the table never drags a centre off the object; when none is
  in the mask, all valid neighbours; when none is valid the grasp is dropped (``no_depth``).
* Widths above the gripper's 0.2021 m are dropped (``too_wide``).
* **Dense object surfaces**: every valid pixel of each 2D mask back-projected (at most
  ``DENSE_POINTS``), kept beside the scene for the doubt score's width check
  (:mod:`annotate.doubt.doubt_features`): the 8192-point cloud is too sparse to tell how wide an object is
  within a finger's slab.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass, field

import numpy as np

from annotate.lift.lift_convention import back_project, intrinsics, rect_to_pose
from model.errors import InputError
from model.geometry.grasp import MAX_WIDTH

N_POINTS = 8192
DENSE_POINTS = 20000
REASONS = ("collision", "misses_object", "too_wide", "no_depth")


@dataclass
class LiftedObject:
    """Every lifted grasp of one object, dropped or not: ``reasons[k]`` is None when grasp k passed."""

    poses: np.ndarray  # (N, 4, 4); rows of dropped-before-pose grasps (no_depth) are NaN
    widths: np.ndarray  # (N,)
    reasons: list[str | None]
    rects: np.ndarray  # (N, 6) the source rows [quality, x, y, w, h, theta]

    def passed(self) -> np.ndarray:
        return np.array([r is None for r in self.reasons], dtype=bool)


@dataclass
class LiftedScene:
    id: str
    points: np.ndarray  # (8192, 6)
    masks: dict[int, np.ndarray]  # (8192,) uint8
    prompts: list[str]
    objects: dict[int, LiftedObject] = field(default_factory=dict)
    dense: dict[int, np.ndarray] = field(default_factory=dict)  # (K, 3) every mask pixel back-projected


def scene_seed(scene_id: str) -> int:
    """A seed that depends on the scene id only, so any worker or shard lifts the same points."""
    return zlib.crc32(scene_id.encode())


def cloud_from_depth(
    image: np.ndarray, depth: np.ndarray, masks: dict[int, np.ndarray], K: np.ndarray, seed: int, n: int = N_POINTS
) -> tuple[np.ndarray, dict[int, np.ndarray]]:
    """Back-projected ``(n, 6)`` points of the valid pixels and each object's ``(n,)`` uint8 point mask."""
    if image.shape[:2] != depth.shape:
        raise InputError(f"image {image.shape[:2]} and depth {depth.shape} differ in size")
    valid = np.isfinite(depth) & (depth > 0)
    rows, cols = np.nonzero(valid)
    if rows.size == 0:
        raise InputError("the depth map has no valid (positive, finite) pixel")
    rng = np.random.default_rng(seed)
    pick = np.sort(rng.choice(rows.size, n, replace=rows.size < n))
    r, c = rows[pick], cols[pick]
    xyz = back_project(c + 0.5, r + 0.5, depth[r, c], K)
    rgb = image[r, c, :3].astype(np.float64) / 255.0
    point_masks = {}
    for i, m in masks.items():
        if m.shape != depth.shape:
            raise InputError(f"mask {i} is {m.shape}, the depth map {depth.shape}")
        point_masks[i] = m[r, c].astype(np.uint8)
    return np.concatenate([xyz, rgb], 1), point_masks


def dense_surface(depth: np.ndarray, mask: np.ndarray, K: np.ndarray, seed: int, n: int = DENSE_POINTS) -> np.ndarray:
    """``(K, 3)`` the object's visible surface: each valid pixel of its mask back-projected (a fixed subset above ``n``)."""
    rows, cols = np.nonzero(mask & np.isfinite(depth) & (depth > 0))
    if rows.size > n:
        keep = np.sort(np.random.default_rng(seed).choice(rows.size, n, replace=False))
        rows, cols = rows[keep], cols[keep]
    return back_project(cols + 0.5, rows + 0.5, depth[rows, cols], K)


def centre_depth(depth: np.ndarray, mask: np.ndarray | None, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """``(N,)`` z-depth at continuous pixel coordinates, bilinear over mask-preferred valid neighbours (NaN if none)."""
    H, W = depth.shape
    u, v = np.asarray(x, float) - 0.5, np.asarray(y, float) - 0.5  # pixel centres sit at +0.5
    c0, r0 = np.floor(u).astype(int), np.floor(v).astype(int)
    fu, fv = u - c0, v - r0
    cols = np.stack([c0, c0 + 1, c0, c0 + 1], 1)
    rows = np.stack([r0, r0, r0 + 1, r0 + 1], 1)
    weights = np.stack([(1 - fu) * (1 - fv), fu * (1 - fv), (1 - fu) * fv, fu * fv], 1)
    inside = (cols >= 0) & (cols < W) & (rows >= 0) & (rows < H)
    cc, rr = cols.clip(0, W - 1), rows.clip(0, H - 1)
    z = depth[rr, cc]
    ok = inside & np.isfinite(z) & (z > 0)
    use = ok & mask[rr, cc] if mask is not None else ok
    use = np.where(use.any(1, keepdims=True), use, ok)
    w = np.where(use, weights, 0.0)
    total = w.sum(1)
    with np.errstate(invalid="ignore", divide="ignore"):
        out = (w * np.where(use, z, 0.0)).sum(1) / total
    return np.where(total > 0, out, np.nan)


def lift_rects(rects: np.ndarray, depth: np.ndarray, mask: np.ndarray | None, K: np.ndarray) -> LiftedObject:
    """Grasp rows ``(N, 6)`` ``[quality, x, y, w, h, theta]`` -> poses, widths and the lifting drop reasons."""
    rects = np.asarray(rects, float).reshape(-1, 6)
    z = centre_depth(depth, mask, rects[:, 1], rects[:, 2])
    has_depth = np.isfinite(z)
    poses = np.full((len(rects), 4, 4), np.nan)
    widths = np.full(len(rects), np.nan)
    if has_depth.any():
        poses[has_depth], widths[has_depth] = rect_to_pose(rects[has_depth, 1:], z[has_depth], K)
    reasons: list[str | None] = []
    for ok, wdt in zip(has_depth, widths):
        reasons.append("no_depth" if not ok else "too_wide" if wdt > MAX_WIDTH else None)
    return LiftedObject(poses, widths, reasons, rects)


def lift_geometry(
    scene_id: str,
    image: np.ndarray,
    depth: np.ndarray,
    masks2d: dict[int, np.ndarray],
    rects: dict[int, np.ndarray],
    prompts: list[str],
) -> LiftedScene:
    """The whole scene before the collision/object filters (those need the cloud; see annotate.lift.grasp_filters)."""
    if depth.ndim != 2:
        raise InputError(f"depth must be (H, W), got {depth.shape}")
    K = intrinsics(depth.shape[1], depth.shape[0])
    points, masks = cloud_from_depth(image, depth, masks2d, K, scene_seed(scene_id))
    objects = {i: lift_rects(rects[i], depth, masks2d.get(i), K) for i in sorted(rects)}
    dense = {i: dense_surface(depth, masks2d[i], K, scene_seed(scene_id) + i) for i in sorted(rects) if i in masks2d}
    return LiftedScene(scene_id, points, masks, list(prompts), objects, dense)
