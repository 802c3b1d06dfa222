"""The paper's metrics (CR, EMD, CFR) and ours (twin-aware CR/EMD, target and confusion rates, grasp success).

Grasp sets are 7-D vectors ``[omega, u, normalised width]`` (model.geometry.grasp); geometric metrics
take poses ``(M, 4, 4)`` and widths ``(M,)`` and a scene's points ``(P, 3)`` or ``(P, 6)``.
The twin-aware distance between two grasps is the smaller of the 7-D distances to the other
grasp and to its 180° twin about the approach axis (the same physical grasp; datasets store
either at random). Every function returns a float and raises InputError on empty or non-finite input, because a
number computed from nothing would be silently wrong.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.spatial.distance import cdist

from model.errors import InputError
from model.geometry.grasp import twin_distance_matrix
from model.geometry.gripper import PARTS, check_geometry, gripper_parts_hit, points_in_closing_volume, points_in_gripper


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


def twin_distances(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``(len(a), len(b))`` twin-aware distances: min of the 7-D distance to each grasp of ``b`` and to its twin."""
    return twin_distance_matrix(_vectors("a", a), _vectors("b", b))


def coverage_rate_twin(gt: np.ndarray, pred: np.ndarray, threshold: float = 0.4) -> float:
    """CR with the twin-aware distance: a detected grasp covers a label it matches up to the 180° turn."""
    return float((twin_distances(gt, pred).min(axis=1) <= threshold).mean())


def earth_movers_distance_twin(gt: np.ndarray, pred: np.ndarray) -> float:
    """EMD with the twin-aware distance as the assignment cost."""
    cost = twin_distances(gt, pred)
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


def mask_iou(predicted: np.ndarray, mask: np.ndarray) -> float:
    """Intersection over union of two ``(P,)`` point masks (a segmentation against the object's); 1 when both are empty."""
    predicted, mask = np.asarray(predicted, dtype=bool), np.asarray(mask, dtype=bool)
    if predicted.shape != mask.shape or predicted.ndim != 1:
        raise InputError(f"masks must be the same (P,) shape, got {predicted.shape} and {mask.shape}")
    union = int((predicted | mask).sum())
    return float((predicted & mask).sum() / union) if union else 1.0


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


def grasp_success(
    points: np.ndarray, masks: Mapping[int, np.ndarray], target: int, poses: np.ndarray, widths: np.ndarray
) -> np.ndarray:
    """``(M,)`` bool: collision-free (CFR rule) and the closing volume holds the target's points and no other object's."""
    points, poses, widths = _geometry(points, poses, widths)
    if target not in masks:
        raise InputError(f"no mask for the target object {target}")
    collides = points_in_gripper(points, poses, widths).any(1)
    inside = points_in_closing_volume(points, poses, widths)
    on_target = inside[:, _mask("mask", masks[target], points.shape[0])].any(1)
    others = [_mask("mask", m, points.shape[0]) for i, m in masks.items() if i != target]
    on_other = inside[:, np.logical_or.reduce(others)].any(1) if others else np.zeros_like(on_target)
    return ~collides & on_target & ~on_other


def success_rate(
    points: np.ndarray, masks: Mapping[int, np.ndarray], target: int, poses: np.ndarray, widths: np.ndarray
) -> float:
    """Grasp success, the headline figure: the fraction of grasps that :func:`grasp_success` accepts."""
    return float(grasp_success(points, masks, target, poses, widths).mean())


def collision_breakdown(
    points: np.ndarray, masks: Mapping[int, np.ndarray], target: int, poses: np.ndarray, widths: np.ndarray
) -> dict[str, float]:
    """What the colliding grasps hit, each as a fraction of all grasps (a grasp may count in several).

    ``any``: collides (1 - CFR); ``background`` / ``target`` / ``other``: a point of no object
    mask, of the named object, of another object lies inside the marker; ``stem`` / ``bar`` /
    ``fingers``: the part of the marker that holds a scene point.
    """
    points, poses, widths = _geometry(points, poses, widths)
    parts = gripper_parts_hit(points, poses, widths)  # (M, P)
    inside = parts > 0
    n = points.shape[0]
    target_mask = _mask("mask", masks[target], n) if target in masks else np.zeros(n, bool)
    others = [_mask("mask", m, n) for i, m in masks.items() if i != target]
    other_mask = np.logical_or.reduce(others) if others else np.zeros(n, bool)
    background = ~(target_mask | other_mask)
    out = {
        "any": float(inside.any(1).mean()),
        "background": float(inside[:, background].any(1).mean()),
        "target": float(inside[:, target_mask].any(1).mean()),
        "other": float(inside[:, other_mask].any(1).mean()),
    }
    for code, name in enumerate(PARTS, start=1):
        out[name] = float((parts == code).any(1).mean())
    return out
