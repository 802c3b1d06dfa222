"""Order detected grasps best first, so "take the top one" means something.

Pure functions. The order is lexicographic: collision-free first, then (when the scene has
masks) on the prompted object, then by *support*: how many of the sampled grasps lie within
the coverage radius (0.4 in the 7-D grasp space, the CR threshold) of this one, a density
estimate that favours grasps many samples agree on over outliers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.distance import cdist

SUPPORT_RADIUS = 0.4


@dataclass(frozen=True)
class GraspChecks:
    """Per-grasp facts ``(M,)``: collides with the scene; on the prompted object; on another object only."""

    collides: np.ndarray
    on_target: np.ndarray | None = None
    on_other: np.ndarray | None = None

    def label(self, i: int) -> str:
        """``collision`` / ``target`` / ``other object`` / ``elsewhere`` (``free`` when there are no masks)."""
        if self.collides[i]:
            return "collision"
        if self.on_target is None:
            return "free"
        if self.on_target[i]:
            return "target"
        if self.on_other is not None and self.on_other[i]:
            return "other object"
        return "elsewhere"


def support(vectors: np.ndarray, radius: float = SUPPORT_RADIUS) -> np.ndarray:
    """``(M,)`` int: for each grasp, the number of other sampled grasps within ``radius`` of it."""
    v = np.asarray(vectors, dtype=np.float64)
    if v.shape[0] == 0:
        return np.zeros(0, dtype=int)
    return (cdist(v, v) < radius).sum(1) - 1


def rank(vectors: np.ndarray, checks: GraspChecks) -> tuple[np.ndarray, np.ndarray]:
    """Indices of the grasps best first, and each grasp's support (in the original order)."""
    sup = support(vectors)
    on_target = checks.on_target if checks.on_target is not None else np.zeros_like(checks.collides)
    # np.lexsort sorts by the last key first; negatives make "more is better" ascend.
    order = np.lexsort((-sup, ~np.asarray(on_target, bool), np.asarray(checks.collides, bool)))
    return order, sup
