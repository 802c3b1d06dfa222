"""What the trained detector thinks of a lifted grasp: its evaluator's P(success) and its own samples nearby.

Two opinions that need no ground truth, for the doubt score (:mod:`annotate.doubt.doubt`):

* ``evaluator``: the checkpoint's learned grasp evaluator (:mod:`model.network.evaluator`) on the lifted
  grasp, for the object's prompt;
* ``agreement``: the grasp distance (:func:`annotate.doubt.doubt_features.grasp_distance`) from the
  lifted grasp to the nearest grasp the detection pipeline delivers for that prompt — a label
  where the model would never grasp is suspect.

Both run through the one detection pipeline (:class:`model.sampling.pipeline.Pipeline`), with its defaults.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from annotate.doubt.doubt_features import grasp_distance
from model.sampling.pipeline import Pipeline
from model.sampling.plan import DetectRequest
from model.threads import fixed_threads

OPINION_SAMPLES = 64  # delivered grasps per prompt the lifted ones are compared with
FAR = 20.0  # grasp-distance units reported when the model delivers nothing


@dataclass(frozen=True)
class OpinionSource:
    """Where a worker loads the detector whose opinion it gives: a checkpoint file and a torch device."""

    checkpoint: str
    device: str | None = None

    def load(self) -> ModelOpinion:
        from model.sampling.detector import Detector

        return ModelOpinion(Pipeline(Detector.from_checkpoint(self.checkpoint, device=self.device)))


class ModelOpinion:
    """Scores lifted grasps with one detector; built once per process (the model loads once)."""

    def __init__(self, pipeline: Pipeline, seed: int = 0) -> None:
        self.pipeline = pipeline
        self.seed = seed

    def score(self, points: np.ndarray, prompt: str, poses: np.ndarray, widths: np.ndarray) -> dict[str, np.ndarray]:
        """``{"evaluator": (M,) P(success) or NaN without an evaluator, "agreement": (M,) distance}``."""
        m = len(widths)
        if m == 0 or not prompt.strip():
            return {"evaluator": np.full(m, np.nan), "agreement": np.full(m, FAR)}
        pts = np.asarray(points, np.float32)
        delivery = self.pipeline.run(pts, DetectRequest(prompt=prompt, n=OPINION_SAMPLES, seed=self.seed))
        ok = delivery.verdicts.passed
        model_poses = delivery.poses[ok] if ok.any() else delivery.poses
        agreement = grasp_distance(np.asarray(poses, float), model_poses).min(1) if len(model_poses) else np.full(m, FAR)
        detector = self.pipeline.detector
        evaluator = detector.evaluator
        if evaluator is None:
            return {"evaluator": np.full(m, np.nan), "agreement": agreement}
        scene = self.pipeline.scenes.get(detector, pts, self.seed)
        text = detector.encode_text([prompt.strip()])[0]
        xyz = np.asarray(points, np.float64)
        with fixed_threads(1):  # the same probabilities whatever the load or the number of workers lifting
            probs = evaluator.predict(scene.context, text, xyz[:, :3], xyz[:, 3:6], np.asarray(poses, float),
                                      np.asarray(widths, float))
        return {"evaluator": probs, "agreement": agreement}
