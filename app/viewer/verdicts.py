"""The verdict on each shown grasp, in one word, for colours and tables: the pipeline's checks plus scoring against masks.

Pure functions. The order of grasps is the detection pipeline's (``model.sampling.pipeline``), which uses
no ground truth; the masks here only *score* what was delivered (did it land on the object the
prompt names?), as the viewer's colours and readouts show it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class GraspVerdicts:
    """Per-grasp facts ``(M,)``: collides; on the prompted object; on another object only; holds points between the fingers."""

    collides: np.ndarray
    on_target: np.ndarray | None = None
    on_other: np.ndarray | None = None
    holds: np.ndarray | None = None

    def label(self, i: int) -> str:
        """``collision`` / ``empty`` / ``target`` / ``other object`` / ``elsewhere`` (``free`` when there are no masks)."""
        if self.collides[i]:
            return "collision"
        if self.holds is not None and not self.holds[i]:
            return "empty"
        if self.on_target is None:
            return "free"
        if self.on_target[i]:
            return "target"
        if self.on_other is not None and self.on_other[i]:
            return "other object"
        return "elsewhere"
