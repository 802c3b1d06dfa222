"""Evaluation of a detector on a Grasp-Anything-6D folder: CR, EMD, CFR, IT, target and confusion rates.

A *pair* is prompt ``i`` of a scene that has a point cloud (prompt ``i`` names object ``i``). For
each pair the detector samples ``n`` grasps; each metric is computed when its inputs exist and
skipped for that pair otherwise, and the averages say how many pairs each one used:

* ``cr``, ``emd``: object ``i``'s ground-truth grasps (non-empty), compared in the 7-D space;
* ``cfr``, ``it_s``: always (the scene points; seconds per pair, scene and text encoding included);
* ``target_rate``: object ``i``'s mask;
* ``confusion_rate``: masks of every prompted object of the scene.

Fine-grained subset (``fine_grained=True``): scenes with a same-category distractor, detected as
two prompts of the scene whose final noun (last alphabetic word, lower-cased, a plural ``s``
dropped) is the same — "the red apple" / "the green apple". Without a category label in the
dataset this is the closest signal the prompts carry.
"""

from __future__ import annotations

import re
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from tqdm import tqdm

from model.detector import Detector
from model.ga6d_io import Dataset, Grasps
from model.grasp import poses_to_vectors
from model.metrics import collision_free_rate, confusion_rate, coverage_rate, earth_movers_distance, target_rate
from model.train_data import Split, split_ids

METRICS = ("cr", "emd", "cfr", "it_s", "target_rate", "confusion_rate")
_WORD = re.compile(r"[a-z]+")


def final_noun(prompt: str) -> str | None:
    """The prompt's last alphabetic word, lower-cased, without a plural ``s`` ("mugs" -> "mug")."""
    words = _WORD.findall(prompt.lower())
    if not words:
        return None
    word = words[-1]
    return word[:-1] if len(word) > 3 and word.endswith("s") and not word.endswith("ss") else word


def has_same_category_distractor(prompts: list[str]) -> bool:
    """Two prompts of the scene share their final noun: a fine-grained scene."""
    nouns = [final_noun(p) for p in prompts]
    nouns = [x for x in nouns if x]
    return len(nouns) != len(set(nouns))


@dataclass(frozen=True)
class EvalPair:
    """Prompt ``obj`` of scene ``scene_id``."""

    scene_id: str
    obj: int
    prompt: str


def eval_pairs(dataset: Dataset, split: Split = "test", *, fine_grained: bool = False, max_pairs: int | None = None) -> tuple[list[EvalPair], dict[str, int]]:
    """The split's scene-prompt pairs in scene-name order, and counts of the scenes skipped and why."""
    pairs: list[EvalPair] = []
    skipped = {"no_point_cloud": 0, "no_prompts": 0, "not_fine_grained": 0}
    for sid in split_ids(dataset.scene_ids(), split):
        files = dataset.files(sid)
        if files.pc is None:
            skipped["no_point_cloud"] += 1
            continue
        prompts = dataset.load_prompts(sid) if files.prompts is not None else None
        if not prompts:
            skipped["no_prompts"] += 1
            continue
        if fine_grained and not has_same_category_distractor(prompts):
            skipped["not_fine_grained"] += 1
            continue
        pairs.extend(EvalPair(sid, i, p) for i, p in enumerate(prompts) if p.strip())
    if max_pairs is not None:
        pairs = pairs[: max(0, max_pairs)]
    return pairs, skipped


@dataclass
class EvalResult:
    """Metric means over the pairs that had their inputs (None when none had), and those counts."""

    metrics: dict[str, float | None]
    pairs: int
    pairs_per_metric: dict[str, int]
    skipped_scenes: dict[str, int] = field(default_factory=dict)
    per_pair: list[dict[str, Any]] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        """The ``--json`` object: the six metrics, ``pairs``, ``pairs_per_metric``, ``skipped_scenes``."""
        return {**self.metrics, "pairs": self.pairs, "pairs_per_metric": dict(self.pairs_per_metric), "skipped_scenes": dict(self.skipped_scenes)}


def detection_metrics(
    points: np.ndarray,
    poses: np.ndarray,
    widths: np.ndarray,
    vectors: np.ndarray,
    *,
    gt: Grasps | None = None,
    masks: dict[int, np.ndarray] | None = None,
    target: int | None = None,
    n_objects: int | None = None,
    it_s: float | None = None,
) -> dict[str, float]:
    """The metrics (keys of :data:`METRICS`) whose inputs exist for one detection of object ``target``.

    CFR always; CR and EMD with ground truth ``gt``; target rate with the target's mask; confusion
    rate when ``masks`` holds every one of the scene's ``n_objects`` objects.
    """
    out: dict[str, float] = {} if it_s is None else {"it_s": it_s}
    out["cfr"] = collision_free_rate(points, poses, widths)
    if gt is not None and len(gt.widths):
        truth = poses_to_vectors(gt.poses, gt.widths)
        out["cr"] = coverage_rate(truth, vectors)
        out["emd"] = earth_movers_distance(truth, vectors)
    masks = masks or {}
    if target is not None and target in masks:
        out["target_rate"] = target_rate(points, masks[target], poses, widths)
        if n_objects is not None and all(j in masks for j in range(n_objects)):
            stacked = np.stack([masks[j] for j in range(n_objects)])
            out["confusion_rate"] = confusion_rate(points, stacked, target, poses, widths)
    return out


def pair_metrics(dataset: Dataset, pair: EvalPair, points: np.ndarray, prompts_n: int, detection) -> dict[str, float]:
    """The metrics whose inputs exist for one pair (keys of :data:`METRICS`)."""
    n_points = points.shape[0]
    masks = {}
    for j in range(prompts_n):
        mask = dataset.load_mask(pair.scene_id, j, n_points)
        if mask is not None:
            masks[j] = mask
    return detection_metrics(
        points,
        detection.poses,
        detection.widths,
        detection.vectors,
        gt=dataset.load_grasps(pair.scene_id, pair.obj),
        masks=masks,
        target=pair.obj,
        n_objects=prompts_n,
        it_s=detection.total_s,
    )


def evaluate(
    detector: Detector,
    dataset: Dataset,
    *,
    split: Split = "test",
    n: int = 64,
    sampler: str = "ddim",
    steps: int | None = None,
    w: float = 0.2,
    npg: bool = True,
    seed: int = 0,
    max_pairs: int | None = None,
    fine_grained: bool = False,
    progress: bool | None = None,
    on_pair: Callable[[dict[str, Any]], None] | None = None,
) -> EvalResult:
    """Detect ``n`` grasps per pair (each pair seeded with ``seed``) and average the metrics.

    ``progress=None`` shows a tqdm bar on stderr when it is a terminal; ``on_pair`` receives each
    pair's record (scene, object, prompt and its metrics) as it finishes.
    """
    pairs, skipped = eval_pairs(dataset, split, fine_grained=fine_grained, max_pairs=max_pairs)
    sums = {k: 0.0 for k in METRICS}
    counts = {k: 0 for k in METRICS}
    records: list[dict[str, Any]] = []
    points_cache: tuple[str, np.ndarray, int] | None = None
    bar = tqdm(pairs, desc="eval", unit="pair", file=sys.stderr, disable=(None if progress is None else not progress))
    for pair in bar:
        if points_cache is None or points_cache[0] != pair.scene_id:
            prompts = dataset.load_prompts(pair.scene_id) or []
            points_cache = (pair.scene_id, dataset.load_points(pair.scene_id), len(prompts))
        _, points, prompts_n = points_cache
        det = detector.detect(points, pair.prompt, n=n, sampler=sampler, steps=steps, w=w, npg=npg, seed=seed)
        values = pair_metrics(dataset, pair, points, prompts_n, det)
        for k, v in values.items():
            sums[k] += v
            counts[k] += 1
        record = {"scene": pair.scene_id, "object": pair.obj, "prompt": pair.prompt, **values}
        records.append(record)
        if on_pair is not None:
            on_pair(record)
        if counts["cr"]:
            bar.set_postfix(cr=f"{sums['cr'] / counts['cr']:.3f}", cfr=f"{sums['cfr'] / counts['cfr']:.3f}")
    bar.close()
    metrics = {k: (sums[k] / counts[k] if counts[k] else None) for k in METRICS}
    return EvalResult(metrics, len(pairs), counts, skipped, records)
