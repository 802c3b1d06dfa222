"""Turn a user's point cloud into the model's input: camera frame, workspace crop, 8192 points.

Pure functions. Units are metres in the camera frame of the Grasp-Anything-6D convention
(x right, y down, z forward, away from the sensor); colours are rgb in [0, 1].
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np

from model.errors import InputError

MODEL_POINTS = 8192
GREY = 0.6


@dataclass(frozen=True)
class Workspace:
    """An axis-aligned box in the camera frame (metres) that keeps the table and what is on it."""

    lower: tuple[float, float, float] = (-0.6, -0.6, 0.2)
    upper: tuple[float, float, float] = (0.6, 0.6, 1.5)

    def __post_init__(self) -> None:
        if len(self.lower) != 3 or len(self.upper) != 3:
            raise InputError("a workspace box needs three lower and three upper bounds")
        if not all(np.isfinite(self.lower)) or not all(np.isfinite(self.upper)):
            raise InputError("workspace bounds must be finite numbers")
        if any(lo >= hi for lo, hi in zip(self.lower, self.upper)):
            raise InputError(f"workspace lower bounds {self.lower} must be below the upper ones {self.upper}")


def as_xyzrgb(cloud: np.ndarray) -> np.ndarray:
    """``(N, 3)`` or ``(N, 6)`` -> float64 ``(N, 6)``; missing colours become grey, 0..255 colours are scaled."""
    arr = np.asarray(cloud)
    if arr.ndim != 2 or arr.shape[1] not in (3, 6):
        raise InputError(f"a point cloud must be (N, 3) xyz or (N, 6) xyz+rgb, got shape {arr.shape}")
    if not np.issubdtype(arr.dtype, np.number):
        raise InputError(f"a point cloud must hold numbers, got dtype {arr.dtype}")
    arr = arr.astype(np.float64)
    finite = np.isfinite(arr).all(1)
    arr = arr[finite]
    if arr.shape[1] == 3:
        arr = np.concatenate([arr, np.full((arr.shape[0], 3), GREY)], 1)
    elif arr.shape[0] and arr[:, 3:].max() > 1.0:
        arr[:, 3:] /= 255.0
    arr[:, 3:] = arr[:, 3:].clip(0.0, 1.0)
    return arr


def crop(points: np.ndarray, workspace: Workspace) -> np.ndarray:
    """The points of ``(N, 6)`` inside ``workspace``."""
    return points[_inside(points, workspace)]


def _inside(points: np.ndarray, workspace: Workspace) -> np.ndarray:
    xyz = points[:, :3]
    return np.all((xyz >= workspace.lower) & (xyz <= workspace.upper), axis=1)


def resample(points: np.ndarray, n: int = MODEL_POINTS, seed: int = 0) -> np.ndarray:
    """Exactly ``n`` points: a random subset when there are more, repeats when there are fewer (same seed, same set)."""
    return points[_resample_rows(points.shape[0], n, seed)]


def _resample_rows(count: int, n: int, seed: int) -> np.ndarray:
    if count == 0:
        raise InputError("no points are left to resample (is the workspace box around the scene?)")
    rng = np.random.default_rng(seed)
    if count >= n:
        return np.sort(rng.choice(count, n, replace=False))
    return np.concatenate([np.arange(count), rng.choice(count, n - count)])


def prepare(cloud: np.ndarray, workspace: Workspace | None = None, n: int = MODEL_POINTS, seed: int = 0, min_points: int = 512) -> np.ndarray:
    """A raw cloud -> the model's ``(n, 6)`` input; refuses a crop that leaves fewer than ``min_points``."""
    return prepare_rows(cloud, workspace, n, seed, min_points)[0]


def prepare_rows(cloud: np.ndarray, workspace: Workspace | None = None, n: int = MODEL_POINTS, seed: int = 0,
                 min_points: int = 512) -> tuple[np.ndarray, np.ndarray]:
    """:func:`prepare`, and the row of ``cloud`` each returned point came from (labels of the raw rows follow them)."""
    arr = np.asarray(cloud)
    finite = np.flatnonzero(np.isfinite(arr).all(1)) if arr.ndim == 2 and np.issubdtype(arr.dtype, np.number) else None
    points = as_xyzrgb(cloud)  # drops the non-finite rows: ``finite`` maps back
    rows = finite if finite is not None else np.arange(points.shape[0])
    if workspace is not None:
        keep = _inside(points, workspace)
        points, rows = points[keep], rows[keep]
    if points.shape[0] < min_points:
        raise InputError(
            f"only {points.shape[0]} points are inside the workspace box (at least {min_points} needed); "
            "widen the box or check that the cloud is in metres in the camera frame (z forward)"
        )
    pick = _resample_rows(points.shape[0], n, seed)
    return points[pick], rows[pick]


MAX_DEPTH = 100.0  # metres: a larger depth pixel is invalid, like a zero or NaN one
MIN_FOCAL, MAX_FOCAL = 1.0, 1e6  # pixels: what a real pinhole camera has


def depth_to_points(
    color: np.ndarray | None, depth: np.ndarray, fx: float, fy: float, cx: float, cy: float, depth_scale: float,
    *, return_pixels: bool = False,
) -> np.ndarray | tuple[np.ndarray, tuple[np.ndarray, np.ndarray]]:
    """An RGB-D frame -> ``(N, 6)`` camera-frame points of the pixels with depth > 0.

    ``depth`` holds raw values; metres = raw / ``depth_scale`` (1000 for millimetre PNGs).
    ``color`` None gives grey points; ``return_pixels`` also returns each point's (row, column).
    Pinhole model in the OpenCV convention (pixel (u, v) centred at integer coordinates), as
    RealSense, Azure Kinect and Open3D intrinsics are given.
    """
    if depth.ndim != 2:
        raise InputError(f"a depth image must be one channel, got shape {depth.shape}")
    if color is not None and color.shape[:2] != depth.shape:
        raise InputError(f"colour {color.shape[:2]} and depth {depth.shape} images differ in size")
    if not (MIN_FOCAL <= fx <= MAX_FOCAL and MIN_FOCAL <= fy <= MAX_FOCAL and depth_scale > 0):
        raise InputError(f"fx and fy must be {MIN_FOCAL:g}..{MAX_FOCAL:g} pixels and depth_scale positive")
    with np.errstate(invalid="ignore"):  # signalling NaNs warn on the cast; they are dropped with the other invalid pixels
        z = depth.astype(np.float64) / float(depth_scale)
    v, u = np.nonzero(np.isfinite(z) & (z > 0) & (z <= MAX_DEPTH))  # beyond MAX_DEPTH: no sensor's reading
    z = z[v, u]
    x = (u - cx) * z / fx
    y = (v - cy) * z / fy
    if color is None:
        rgb = np.full((v.size, 3), GREY)
    else:
        rgb = color[v, u, :3].astype(np.float64)
        if np.issubdtype(color.dtype, np.integer):
            rgb /= float(np.iinfo(color.dtype).max)
    points = np.concatenate([np.stack([x, y, z], 1), rgb], 1)
    return (points, (v, u)) if return_pixels else points


def cloud_digest(points: np.ndarray) -> str:
    """A cloud's identity for the in-memory caches (scene encodings, grounding proposals): its points' bytes at the
    model's float32 precision."""
    return hashlib.blake2b(np.ascontiguousarray(points, dtype=np.float32).tobytes(), digest_size=16).hexdigest()
