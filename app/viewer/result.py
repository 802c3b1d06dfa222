"""A finished detection as the viewer shows it, and how it is scored against the scene's masks.

The pipeline ranks and checks the grasps (:mod:`model.sampling.pipeline`); this only adds what a viewer
user reads beside them: which object the prompt names, whether each grasp landed on it, the
paper metrics of the delivered and the raw sample, and which scene prompt the learned negative
is nearest to. Scoring never changes the order.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from app.viewer import glyphs, verdicts
from app.prompt_match import match_prompt
from app.clouds.scene_sources import ViewScene
from model.sampling.detector import Detection, Detector
from model.evaluation.evaluate import detection_metrics
from model.evaluation.metrics import grasp_landing
from model.sampling.pipeline import MIN_HELD_POINTS, Delivery
from model.sampling.plan import DetectRequest


@dataclass(frozen=True)
class DetectSettings(DetectRequest):
    """A detection request (every default from ``model.sampling.pipeline``) plus the viewer's comparison toggle."""

    compare: bool = False

    def request(self) -> DetectRequest:
        """The pipeline request these settings hold."""
        return DetectRequest(**{f.name: getattr(self, f.name) for f in fields(DetectRequest)})


@dataclass
class Result:
    """A finished detection as shown: the pipeline's delivery (best first), its scoring against masks, this sample's metrics.

    ``checks`` colour the grippers: the pipeline's own checks, plus, where the scene has masks,
    whether each grasp landed on the object the prompt names (scoring only, never ranking).
    """

    settings: DetectSettings
    delivery: Delivery
    checks: verdicts.GraspVerdicts
    metrics: dict[str, Any] = field(default_factory=dict)
    raw_metrics: dict[str, Any] = field(default_factory=dict)
    target: int | None = None
    target_similarity: float | None = None
    negative_nearest: list[tuple[str, float]] = field(default_factory=list)
    compare: Detection | None = None  # the other guidance setting, same seed, when "compare" is on

    @property
    def detection(self) -> Detection:
        """The delivered grasps as a :class:`Detection` (best first)."""
        d = self.delivery
        return Detection(d.poses, d.widths, d.vectors, d.timings["encode"], d.timings["sample"], d.timings["total"], d.raw.negative)

    @property
    def order(self) -> np.ndarray:
        """Indices best first: the pipeline already delivers in that order."""
        return np.arange(len(self.delivery.widths))

    @property
    def support(self) -> np.ndarray:
        """How many grasps (twins counted as one) agree with each delivered grasp."""
        return self.delivery.verdicts.support

    @property
    def ungrounded(self) -> bool:
        """The prompt was grounded and nothing in the cloud matched it: the grasps are the model's own guesses."""
        g = self.delivery.grounding
        return g is not None and not g.found

    def colours(self) -> np.ndarray:
        """The delivered grippers' colours: their check labels, greyed when nothing matched the prompt."""
        c = glyphs.colours(self.labels())
        return glyphs.greyed(c) if self.ungrounded else c

    @property
    def shown_object(self) -> np.ndarray | None:
        """``(N,)`` per point, 0..1: the grasped object (grounded or pointed at), else the segmentation head's guess."""
        g = self.delivery.grounding
        if g is not None and g.mask is not None:
            return g.mask.astype(np.float64)
        return self.delivery.segment

    def labels(self) -> list[str]:
        """Each delivered grasp's check label, in delivered order (the gripper colours)."""
        return [self.checks.label(i) for i in range(len(self.delivery.widths))]

    def ranked(self) -> list[dict[str, Any]]:
        """The grasps best first, JSON-ready: rank, pose, width, the pipeline's checks, and the scoring label."""
        return [{**g, "index": g["rank"] - 1, "check": self.checks.label(g["rank"] - 1)} for g in self.delivery.grasps()]


def score_result(
    detector: Detector, scene: ViewScene, settings: DetectSettings, delivery: Delivery, compare: Delivery | None = None,
    focus: int | None = None, quick: bool = False,
) -> Result:
    """Score a delivery (and its raw sample) against the scene's masks and labels, where it has them.

    The target is the scene object the prompt names (:func:`app.prompt_match.match_prompt`), else
    ``focus``, the object the user picked. ``quick``: only what colours the grippers (an early
    delivery shown while the rest is drawn): no metrics.
    """
    points = scene.points[:, :3]
    target, similarity = match_prompt(detector.text_encoder, settings.prompt, scene.prompts)
    if target is None:
        target, similarity = focus, None
    on_target = on_other = None
    if target is not None and target in scene.masks:
        on_target, on_other = grasp_landing(points, scene.masks, target, delivery.poses, delivery.widths)
    v = delivery.verdicts
    checks = verdicts.GraspVerdicts(v.collides, on_target, on_other, v.held >= MIN_HELD_POINTS)
    kw = dict(gt=scene.grasps.get(target) if target is not None else None, masks=scene.masks, target=target,
              n_objects=len(scene.prompts) or None)
    if quick:
        return Result(settings, delivery, checks, target=target, target_similarity=similarity)
    metrics = detection_metrics(points, delivery.poses, delivery.widths, delivery.vectors, **kw)
    raw = delivery.raw_sample
    raw_metrics = metrics if settings.raw else detection_metrics(points, raw.poses, raw.widths, raw.vectors, **kw)
    other = None
    if compare is not None:
        other = Detection(compare.poses, compare.widths, compare.vectors, 0.0, 0.0, compare.timings["total"])
    nearest = negative_nearest(detector, scene.prompts, delivery.raw.negative)
    return Result(settings, delivery, checks, metrics, raw_metrics, target, similarity, nearest, other)


def negative_nearest(detector: Detector, prompts: list[str], negative: np.ndarray | None) -> list[tuple[str, float]]:
    """The scene prompts by cosine similarity to the learned negative embedding, nearest first."""
    if negative is None or not prompts:
        return []
    emb = detector.text_encoder.encode(list(prompts)).numpy()
    emb /= np.linalg.norm(emb, axis=1, keepdims=True) + 1e-12
    sims = emb @ (negative / (np.linalg.norm(negative) + 1e-12))
    return sorted(zip(prompts, map(float, sims)), key=lambda kv: -kv[1])
