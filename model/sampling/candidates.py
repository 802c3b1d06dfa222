"""The candidates of one detection, drawn in one round or two: what the pipeline has checked so far.

A viewer shows a detection's first round early (:meth:`model.sampling.pipeline.Pipeline.run`'s
``on_first``): the first ``n`` candidates are drawn, checked and delivered while the rest are drawn.
:class:`Candidates` keeps every round's samples with their exact checks (stage 2) and the grasp
evaluator's probabilities, so the final delivery re-scores only what is new.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np

from model.geometry.gripper import grasp_checks
from model.grounding.ground import Grounding
from model.sampling.detector import Detection, EncodedScene
from model.sampling.plan import DetectionPlan, DetectRequest


def sample_rounds(plan: DetectionPlan) -> list[tuple[int, int]]:
    """The rows of ``plan.samples`` drawn in each round when a caller shows a first round early: the first
    ``n`` (one delivery's worth), then the rest.

    Only a deterministic sampler (DDIM) splits: its rows are the ones a single batch draws (up to float
    rounding), so a viewer that shows the first round gets the grasps the API returns. DDPM draws noise
    at every step and runs in one round. A second round costs about 45 ms more in all (20 more steps'
    fixed cost, measured on the demo scenes), so callers that show nothing early draw one batch.
    """
    n = plan.request.n if plan.request is not None else plan.samples
    if plan.sampler != "ddim" or plan.samples <= n:
        return [(0, plan.samples)]
    return [(0, n), (n, plan.samples)]


def neutral_rows(plan: DetectionPlan, share: float) -> int | None:
    """The row of ``plan.samples`` from which a grounded object's candidates are drawn with the neutral prompt
    (``share`` of them, the last rows: the raw samples, the first ``n``, stay the words'); None for none."""
    if share <= 0:
        return None
    return min(max(int(round(plan.samples * (1.0 - share))), 0), plan.samples)


class Candidates:
    """The candidates of one detection drawn so far, with their checks and the evaluator's probabilities kept."""

    def __init__(self, plan: DetectionPlan, request: DetectRequest, pts: np.ndarray, xyz: np.ndarray, scene: EncodedScene,
                 chosen: np.ndarray | None, grounding: Grounding | None) -> None:
        self.plan, self.request, self.pts, self.xyz, self.scene = plan, request, pts, xyz, scene
        self.chosen, self.grounding = chosen, grounding
        self.parts: list[Detection] = []
        self.collides = np.zeros(0, bool)
        self.held = np.zeros(0, int)
        self.widths = np.zeros(0)
        self.sample_s = self.check_s = 0.0
        self._probs = np.zeros(0)

    def add(self, part: Detection, sample_s: float) -> None:
        """A round's samples: checked now (stage 2) and added."""
        start = time.perf_counter()
        collides, held = grasp_checks(self.xyz, part.poses, part.widths)
        self.check_s += time.perf_counter() - start
        self.sample_s += sample_s
        self.parts.append(part)
        self.collides, self.held = np.concatenate([self.collides, collides]), np.concatenate([self.held, held])
        self.widths = np.concatenate([self.widths, part.widths])

    def detection(self) -> Detection:
        """Every candidate so far as one :class:`Detection` (rows in draw order)."""
        if len(self.parts) == 1:
            return self.parts[0]
        p = self.parts
        return Detection(np.concatenate([d.poses for d in p]), np.concatenate([d.widths for d in p]),
                         np.concatenate([d.vectors for d in p]), p[0].encode_s, sum(d.sample_s for d in p),
                         sum(d.total_s for d in p), p[0].negative)

    def probs(self, m: int) -> np.ndarray:
        """``(m,)`` the evaluator's kept probabilities (NaN where none is kept)."""
        out = np.full(m, np.nan)
        out[:len(self._probs)] = self._probs
        return out

    def keep_probs(self, probs: np.ndarray, moves: Sequence[str]) -> None:
        """Keep the probabilities of candidates as drawn (a repaired one's pose is not its raw pose)."""
        self._probs = np.where(np.array([not m for m in moves], bool), probs, np.nan)
