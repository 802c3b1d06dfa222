"""Doubt for every lifted grasp of a scene: the parts, the score and the reasons the review store keeps."""

from __future__ import annotations

import numpy as np

from annotate.doubt.doubt import Doubt, DoubtModel, load
from annotate.doubt.doubt_features import LazyNormals, grasp_features, point_labels, rect_duplicates
from annotate.lift.lift import LiftedScene
from annotate.doubt.model_opinion import ModelOpinion

FILTER_DOUBT = 1.0  # a grasp the filters rejected is wrong as far as the machine knows


def object_parts(lifted: LiftedScene, obj: int, idx: np.ndarray, opinion: ModelOpinion | None,
                 cache: dict | None = None) -> dict[str, np.ndarray]:
    """Every part (:data:`annotate.doubt.doubt_features.FEATURES`, ``evaluator``, ``agreement``) for grasps ``idx`` of ``obj``."""
    cache = {} if cache is None else cache
    xyz = lifted.points[:, :3]
    if "labels" not in cache:
        cache["labels"] = point_labels(len(xyz), lifted.masks)
        cache["normals"] = LazyNormals(xyz)
    o = lifted.objects[obj]
    parts = grasp_features(xyz, cache["labels"], cache["normals"], obj, o.poses[idx], o.widths[idx], lifted.dense.get(obj))
    parts["duplicate_2d"] = rect_duplicates(o.rects, idx)
    prompt = lifted.prompts[obj] if obj < len(lifted.prompts) else ""
    if opinion is not None and prompt:
        parts.update(opinion.score(lifted.points, prompt, o.poses[idx], o.widths[idx]))
    else:
        parts.update(evaluator=np.full(len(idx), np.nan), agreement=np.full(len(idx), np.nan))
    return parts


def score_scene(lifted: LiftedScene, opinion: ModelOpinion | None = None,
                model: DoubtModel | None = None) -> dict[int, list[Doubt]]:
    """Per object, one :class:`Doubt` per lifted grasp (in row order), for :meth:`ReviewStore.put_lifted`."""
    model = model or load()
    cache: dict = {}
    out: dict[int, list[Doubt]] = {}
    for obj, o in lifted.objects.items():
        doubts: list[Doubt | None] = [None] * len(o.reasons)
        for k, r in enumerate(o.reasons):
            if r is not None:
                doubts[k] = Doubt(FILTER_DOUBT, {}, [f"the {r.replace('_', ' ')} filter rejects it"])
        idx = np.nonzero(o.passed())[0]
        if len(idx):
            parts = object_parts(lifted, obj, idx, opinion, cache)
            scores, reasons = model.score(parts), model.reasons(parts)
            for j, k in enumerate(idx):
                one = {name: round(float(v[j]), 6) for name, v in parts.items()}
                doubts[k] = Doubt(float(scores[j]), one, reasons[j])
        out[obj] = [d for d in doubts if d is not None]
    return out

