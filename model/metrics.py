"""The paper's metrics (CR, EMD, CFR) and ours (target rate, confusion rate), as DESIGN.md defines them.

Grasp sets are 7-D vectors ``[omega, u, normalised width]`` (model.grasp); geometric metrics
take poses ``(M, 4, 4)`` and widths ``(M,)`` and a scene's points ``(P, 3)`` or ``(P, 6)``.
Every function returns a float and raises InputError on empty or non-finite input, because a
number computed from nothing would be silently wrong.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.spatial.distance import cdist

from model.errors import InputError
from model.gripper import points_in_closing_volume, points_in_gripper


def _vectors(name: str, arr: np.ndarray) -> np.ndarray:
    arr = np.asarray(arr, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 7:
        raise InputError(f"{name} must be (N, 7) grasp vectors, got shape {arr.shape}")
    if arr.shape[0] == 0:
        raise InputError(f"{name} is empty")
    if not np.isfinite(arr).all():
        raise InputError(f"{name} contains NaN or inf")
    return arr


def _geometry(points: np.ndarray, poses: np.ndarray, widths: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    points = np.asarray(points, dtype=np.float64)
    poses = np.asarray(poses, dtype=np.float64)
    widths = np.asarray(widths, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] not in (3, 6) or points.shape[0] == 0:
        raise InputError(f"points must be a non-empty (P, 3) or (P, 6) array, got shape {points.shape}")
    if poses.ndim != 3 or poses.shape[1:] != (4, 4) or poses.shape[0] == 0:
        raise InputError(f"poses must be a non-empty (M, 4, 4) array, got shape {poses.shape}")
    if widths.shape != (poses.shape[0],):
        raise InputError(f"widths must be ({poses.shape[0]},), got shape {widths.shape}")
    for name, arr in (("points", points), ("poses", poses), ("widths", widths)):
        if not np.isfinite(arr).all():
            raise InputError(f"{name} contains NaN or inf")
    return points[:, :3], poses, widths


def _mask(name: str, mask: np.ndarray, n_points: int) -> np.ndarray:
    mask = np.asarray(mask)
    if mask.shape[-1] != n_points:
        raise InputError(f"{name} has {mask.shape[-1]} entries but there are {n_points} points")
    return mask.astype(bool)


def coverage_rate(gt: np.ndarray, pred: np.ndarray, threshold: float = 0.4) -> float:
    """Fraction of ground-truth grasps with a detected grasp within ``threshold`` (Euclidean, 7-D)."""
    gt, pred = _vectors("gt", gt), _vectors("pred", pred)
    return float((cdist(gt, pred).min(axis=1) <= threshold).mean())


def earth_movers_distance(gt: np.ndarray, pred: np.ndarray) -> float:
    """Mean distance of the optimal one-to-one assignment (Hungarian) between the two sets, 7-D."""
    gt, pred = _vectors("gt", gt), _vectors("pred", pred)
    cost = cdist(gt, pred)
    rows, cols = linear_sum_assignment(cost)
    return float(cost[rows, cols].mean())


def collision_free_rate(points: np.ndarray, poses: np.ndarray, widths: np.ndarray) -> float:
    """Fraction of detected grasps whose gripper marker contains no scene point (reference rule)."""
    points, poses, widths = _geometry(points, poses, widths)
    return float(1.0 - points_in_gripper(points, poses, widths).any(axis=1).mean())


def target_rate(points: np.ndarray, mask: np.ndarray, poses: np.ndarray, widths: np.ndarray) -> float:
    """Fraction of detected grasps whose closing volume holds at least one point of the prompted object."""
    points, poses, widths = _geometry(points, poses, widths)
    mask = _mask("mask", mask, points.shape[0])
    if mask.ndim != 1:
        raise InputError(f"mask must be (P,), got shape {mask.shape}")
    inside = points_in_closing_volume(points, poses, widths)
    return float(inside[:, mask].any(axis=1).mean())


def confusion_rate(
    points: np.ndarray, masks: np.ndarray, target: int, poses: np.ndarray, widths: np.ndarray
) -> float:
    """Fraction of detected grasps whose closing volume holds another object's points and none of the target's."""
    points, poses, widths = _geometry(points, poses, widths)
    masks = _mask("masks", masks, points.shape[0])
    if masks.ndim != 2 or masks.shape[0] == 0:
        raise InputError(f"masks must be (K, P) with K > 0, got shape {masks.shape}")
    if not 0 <= int(target) < masks.shape[0]:
        raise InputError(f"target {target} is not an object index in 0..{masks.shape[0] - 1}")
    inside = points_in_closing_volume(points, poses, widths)
    hits = inside.astype(np.float32) @ masks.T.astype(np.float32) > 0  # (M, K): grasp m holds points of object k
    on_target = hits[:, int(target)]
    on_other = np.delete(hits, int(target), axis=1).any(axis=1)
    return float((on_other & ~on_target).mean())
