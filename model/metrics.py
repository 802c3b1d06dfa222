"""The paper's metrics (CR, EMD, CFR) and ours (target rate, confusion rate), as DESIGN.md defines them.

Grasp sets are 7-D vectors ``[omega, u, normalised width]`` (model.grasp); geometric metrics
take poses ``(M, 4, 4)`` and widths ``(M,)`` and a scene's points ``(P, 3)`` or ``(P, 6)``.
Every function returns a float and raises InputError on empty or non-finite input, because a
number computed from nothing would be silently wrong.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.spatial.distance import cdist

from model.errors import InputError
from model.gripper import check_geometry, points_in_closing_volume, points_in_gripper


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
    """The gripper tests' validation, plus what a rate needs: something to count, widths exactly (M,)."""
    points, poses, checked_widths = check_geometry(points, poses, widths)
    if points.shape[0] == 0:
        raise InputError("points must be non-empty")
    if poses.shape[0] == 0:
        raise InputError("poses must be non-empty")
    if np.shape(widths) != (poses.shape[0],):
        raise InputError(f"widths must be ({poses.shape[0]},), got shape {np.shape(widths)}")
    return points, poses, checked_widths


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
    _, on_other_only = grasp_landing(points, dict(enumerate(masks)), int(target), poses, widths)
    return float(on_other_only.mean())


def grasp_landing(
    points: np.ndarray, masks: Mapping[int, np.ndarray], target: int, poses: np.ndarray, widths: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Per grasp ``(M,)`` bool: its closing volume holds the target's points; it holds other objects' points only.

    ``masks`` maps object index -> ``(P,)`` mask and must hold ``target``; every other entry is an
    "other" object. The building block of the target and confusion rates, per grasp.
    """
    inside = points_in_closing_volume(points, poses, widths)  # (M, P)
    on_target = inside[:, np.asarray(masks[target], bool)].any(1)
    others = [np.asarray(m, bool) for i, m in masks.items() if i != target]
    if not others:
        return on_target, np.zeros_like(on_target)
    return on_target, inside[:, np.logical_or.reduce(others)].any(1) & ~on_target
