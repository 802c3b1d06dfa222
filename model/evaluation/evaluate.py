"""Evaluation on a Grasp-Anything-6D folder: raw and delivered CR, EMD (reference and twin-aware), CFR, IT, target, confusion and success rates.

A *pair* is prompt ``i`` of a scene that has a point cloud (prompt ``i`` names object ``i``). For
each pair the detection pipeline (``model.sampling.pipeline``) returns ``n`` grasps (*delivered*) from
its raw samples, whose first ``n`` are scored too (*raw*, the paper's protocol); each metric is computed when its inputs exist and
skipped for that pair otherwise, and the averages say how many pairs each one used:

* ``cr``, ``emd``, ``cr_twin``, ``emd_twin``: object ``i``'s ground-truth grasps (non-empty), in the 7-D space;
* ``cfr``, ``it_s``: always (the scene points; seconds per pair, scene and text encoding included);
* ``target_rate``, ``success_rate`` and the collision breakdown: object ``i``'s mask;
* ``confusion_rate``: masks of every prompted object of the scene.

Fine-grained subset (``fine_grained=True``): scenes with a same-category distractor, detected as
two prompts of the scene whose final noun (last alphabetic word, lower-cased, a plural ``s``
dropped) is the same — "the red apple" / "the green apple". Without a category label in the
dataset this is the closest signal the prompts carry.
"""

from __future__ import annotations

import copy
import re
import sys
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np
from tqdm import tqdm

from model.sampling.detector import Detector
from model.io.ga6d_io import Dataset, Grasps
from model.geometry.grasp import poses_to_vectors
from model.evaluation.metrics import (
    collision_breakdown,
    collision_free_rate,
    confusion_rate,
    mask_iou,
    coverage_rate,
    coverage_rate_twin,
    earth_movers_distance,
    earth_movers_distance_twin,
    success_rate,
    target_rate,
)
from model.evaluation.grounding_eval import abstention_summary, absent_draws, present_record
from model.sampling.pipeline import Pipeline
from model.sampling.plan import DetectRequest
from model.io.splits import Split, split_ids

if TYPE_CHECKING:
    from model.executors import WorkerPool

METRICS = ("cr", "emd", "cr_twin", "emd_twin", "cfr", "it_s", "target_rate", "confusion_rate", "success_rate", "seg_iou")
COLLISION_KEYS = ("any", "background", "target", "other", "stem", "bar", "fingers")
SMALL_OBJECT_POINTS = 150  # an object with fewer points than this (1.8 % of 8192) is "small": markers, hammers, small balls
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
    """Delivered and raw metric means over the pairs that had their inputs (None when none had), and those counts.

    *Delivered*: the grasps the pipeline returns (checked, repaired, ranked without ground truth).
    *Raw*: the first ``n`` samples as drawn, the paper's protocol.
    """

    metrics: dict[str, float | None]
    pairs: int
    pairs_per_metric: dict[str, int]
    skipped_scenes: dict[str, int] = field(default_factory=dict)
    per_pair: list[dict[str, Any]] = field(default_factory=list)
    raw: dict[str, float | None] = field(default_factory=dict)
    collisions: dict[str, float] = field(default_factory=dict)
    raw_collisions: dict[str, float] = field(default_factory=dict)
    settings: dict[str, Any] = field(default_factory=dict)
    abstention: dict[str, Any] | None = None  # grounding rates, present and absent prompts (a checkpoint with a matcher)
    absent_records: list[dict[str, Any]] = field(default_factory=list)

    def by_size(self) -> dict[str, dict[str, float | int | None]]:
        """Target rate and grasp success, delivered and raw, of small objects (mask under
        :data:`SMALL_OBJECT_POINTS` points) and of the others: where thin and small objects fall behind."""
        out = {}
        for name, small in (("small", True), ("large", False)):
            rows = [r for r in self.per_pair if "mask_points" in r and (r["mask_points"] < SMALL_OBJECT_POINTS) == small]
            cell: dict[str, float | int | None] = {"pairs": len(rows)}
            for key in ("target_rate", "success_rate"):
                cell[key] = float(np.mean([r[key] for r in rows])) if rows else None
                cell[f"raw_{key}"] = float(np.mean([r["raw"][key] for r in rows])) if rows else None
            out[name] = cell
        return out

    def to_dict(self) -> dict[str, Any]:
        """The ``--json`` object: delivered metrics at the top level, the raw ones under ``"raw"`` (same keys)."""
        return {**self.metrics, "collisions": dict(self.collisions),
                "raw": {**self.raw, "collisions": dict(self.raw_collisions)},
                "pairs": self.pairs, "pairs_per_metric": dict(self.pairs_per_metric),
                "skipped_scenes": dict(self.skipped_scenes), "by_size": self.by_size(), "abstention": self.abstention,
                **self.settings}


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
) -> dict[str, Any]:
    """The metrics (keys of :data:`METRICS`) whose inputs exist for one detection of object ``target``.

    CFR always; CR and EMD (reference and twin-aware) with ground truth ``gt``; target rate,
    grasp success and the collision breakdown (``"collisions"``) with the target's mask;
    confusion rate when ``masks`` holds every one of the scene's ``n_objects`` objects.
    """
    out: dict[str, Any] = {} if it_s is None else {"it_s": it_s}
    out["cfr"] = collision_free_rate(points, poses, widths)
    if gt is not None and len(gt.widths):
        truth = poses_to_vectors(gt.poses, gt.widths)
        out["cr"] = coverage_rate(truth, vectors)
        out["emd"] = earth_movers_distance(truth, vectors)
        out["cr_twin"] = coverage_rate_twin(truth, vectors)
        out["emd_twin"] = earth_movers_distance_twin(truth, vectors)
    masks = masks or {}
    if target is not None and target in masks:
        out["target_rate"] = target_rate(points, masks[target], poses, widths)
        out["success_rate"] = success_rate(points, masks, target, poses, widths)
        out["collisions"] = collision_breakdown(points, masks, target, poses, widths)
        if n_objects is not None and all(j in masks for j in range(n_objects)):
            stacked = np.stack([masks[j] for j in range(n_objects)])
            out["confusion_rate"] = confusion_rate(points, stacked, target, poses, widths)
    return out


def scene_masks(dataset: Dataset, scene_id: str, n_prompts: int, n_points: int) -> dict[int, np.ndarray]:
    """The scene's object masks that exist, by object index (for scoring only)."""
    masks = {}
    for j in range(n_prompts):
        mask = dataset.load_mask(scene_id, j, n_points)
        if mask is not None:
            masks[j] = mask
    return masks


class _Means:
    """Running means of metric dicts (and of their ``collisions`` breakdowns)."""

    def __init__(self) -> None:
        self.sums = {k: 0.0 for k in METRICS}
        self.counts = {k: 0 for k in METRICS}
        self.coll = {k: 0.0 for k in COLLISION_KEYS}
        self.coll_n = 0

    def add(self, values: dict[str, Any]) -> None:
        for k, v in values.items():
            if k == "collisions":
                for c in COLLISION_KEYS:
                    self.coll[c] += v[c]
                self.coll_n += 1
            else:
                self.sums[k] += v
                self.counts[k] += 1

    def mean(self, key: str) -> float | None:
        return self.sums[key] / self.counts[key] if self.counts[key] else None

    def means(self) -> dict[str, float | None]:
        return {k: self.mean(k) for k in METRICS}

    def collisions(self) -> dict[str, float]:
        return {k: v / self.coll_n for k, v in self.coll.items()} if self.coll_n else {}


def evaluate(
    detector: Detector,
    dataset: Dataset,
    *,
    split: Split = "test",
    request: DetectRequest | None = None,
    max_pairs: int | None = None,
    fine_grained: bool = False,
    progress: bool | None = None,
    on_pair: Callable[[dict[str, Any]], None] | None = None,
    pipeline: Pipeline | None = None,
    absent_prompts: int = 0,
    workers: EvalWorkers | None = None,
    pool: WorkerPool | None = None,
) -> EvalResult:
    """Run the detection pipeline per pair (each pair seeded with ``request.seed``) and average raw and delivered metrics.

    ``request``'s prompt is replaced by each pair's. Ground truth only scores: the pipeline never
    sees it. ``progress=None`` shows a tqdm bar on stderr when it is a terminal; ``on_pair``
    receives each pair's record (scene, object, prompt, delivered metrics, ``"raw"``, ``"grounding"``) as it finishes.
    ``absent_prompts`` K: per evaluated scene, K prompts of other scenes that name none of its objects
    are grounded (grounding only: what a user is told, not grasps) to measure abstention. ``workers``: the pairs
    scored by worker processes or on Ray (:mod:`model.executors`), each loading the same checkpoint and dataset;
    the results come back in pair order, so the metrics are those of one process. ``pool``: workers already
    started (:meth:`EvalWorkers.pool`), kept for several evaluations.
    """
    request = request or DetectRequest(prompt="-")
    pipeline = pipeline or Pipeline(detector)
    pairs, skipped = eval_pairs(dataset, split, fine_grained=fine_grained, max_pairs=max_pairs)
    delivered, raw = _Means(), _Means()
    records: list[dict[str, Any]] = []
    bar = tqdm(total=len(pairs), desc="eval", unit="pair", file=sys.stderr, disable=(None if progress is None else not progress))
    plan = pipeline.plan(replace(request, prompt="x"))
    npg, form = plan.npg, plan.form
    for values, raw_values, record in _scored(pipeline, dataset, pairs, request, workers, pool):
        delivered.add(values)
        raw.add(raw_values)
        records.append(record)
        if on_pair is not None:
            on_pair(record)
        bar.update(1)
        if delivered.counts["success_rate"]:
            bar.set_postfix(success=f"{delivered.mean('success_rate'):.3f}", raw=f"{raw.mean('success_rate'):.3f}")
    bar.close()
    absent = _absent_records(pipeline, dataset, pairs, absent_prompts, request.seed) if absent_prompts and pipeline.grounder else []
    present = [r["grounding"] for r in records if r["grounding"] is not None and r["grounding"]["source"] == "prompt"]
    abstention = abstention_summary(present, absent) if pipeline.grounder is not None and request.ground else None
    settings = {"npg": npg, "guidance": form.name if npg else None, "w": form.w if npg else None,
                "w_neg": form.w_neg if npg else None, "sampler": request.sampler,
                "steps": plan.steps,
                "n": request.n, "seed": request.seed, "raw_only": request.raw,
                "oversample": 1 if request.raw else request.oversample, "repair": request.repair and not request.raw,
                "evaluator": None if request.raw else pipeline.evaluator_name,
                "grounding": pipeline.grounder is not None and request.ground, "absent_prompts": absent_prompts}
    return EvalResult(delivered.means(), len(pairs), dict(delivered.counts), skipped, records, raw.means(),
                      delivered.collisions(), raw.collisions(), settings, abstention, absent)


@dataclass(frozen=True)
class EvalWorkers:
    """Where the pairs are scored and what a worker loads: the checkpoint and the dataset as the command opened them."""

    checkpoint: str
    open_dataset: Callable[..., Any]  # a module-level function (sent to the workers by name), e.g. the command's opener
    open_args: tuple = ()
    open_kwargs: tuple = ()  # (name, value) pairs
    executor: str | None = None  # model.executors.choose: processes for several workers, else local
    count: int = 1
    address: str | None = None
    device: str | None = "cpu"

    def pool(self) -> WorkerPool:
        """Workers that load the checkpoint and dataset once and score the pairs of any number of evaluations
        (``with workers.pool() as pool: evaluate(..., pool=pool)``; a whole ``tables`` job shares one)."""
        from model.executors import WorkerPool, choose

        return WorkerPool(_init_scorer, (self,), executor=choose(self.executor, self.count), workers=self.count,
                          address=self.address)


PAIRS_PER_TASK = 8  # pairs a worker scores per task (consecutive pairs share a scene's cloud and masks)


def score_pair(pipeline: Pipeline, dataset: Dataset, pair: EvalPair, request: DetectRequest,
               cache: dict) -> tuple[dict[str, Any], dict[str, Any], dict[str, Any]]:
    """One pair through the pipeline, scored raw and delivered: ``(delivered metrics, raw metrics, its record)``."""
    if cache.get("scene") != pair.scene_id:
        prompts = dataset.load_prompts(pair.scene_id) or []
        pts = dataset.load_points(pair.scene_id)
        cache.update(scene=pair.scene_id, points=pts, prompts_n=len(prompts),
                     masks=scene_masks(dataset, pair.scene_id, len(prompts), pts.shape[0]))
    points, prompts_n, masks = cache["points"], cache["prompts_n"], cache["masks"]
    out = pipeline.run(points, replace(request, prompt=pair.prompt))
    gt = dataset.load_grasps(pair.scene_id, pair.obj)
    kw = dict(gt=gt, masks=masks, target=pair.obj, n_objects=prompts_n)
    values = detection_metrics(points, out.poses, out.widths, out.vectors, it_s=out.timings["total"], **kw)
    r = out.raw_sample
    raw_values = detection_metrics(points, r.poses, r.widths, r.vectors, it_s=out.raw.total_s, **kw)
    if out.segment is not None and pair.obj in masks:  # the head's mask of the named object, at p > 0.5
        values["seg_iou"] = raw_values["seg_iou"] = mask_iou(out.segment > 0.5, masks[pair.obj])
    record = {"scene": pair.scene_id, "object": pair.obj, "prompt": pair.prompt, **values, "passed": out.passed,
              "raw": raw_values,
              "grounding": None if out.grounding is None else present_record(out.grounding, masks.get(pair.obj))}
    if pair.obj in masks:
        record["mask_points"] = int(np.count_nonzero(masks[pair.obj]))
    return values, raw_values, record


def _scored(pipeline: Pipeline, dataset: Dataset, pairs: list[EvalPair], request: DetectRequest,
            workers: EvalWorkers | None, pool: WorkerPool | None):
    """Each pair's :func:`score_pair`, in pair order: here, by the workers of ``pool``, or by a pool of ``workers``."""
    if pool is None and workers is not None:
        with workers.pool() as own:
            yield from _scored(pipeline, dataset, pairs, request, None, own)
        return
    if pool is None:  # no workers: here, with this pipeline
        cache: dict = {}
        for pair in pairs:
            yield score_pair(pipeline, dataset, pair, request, cache)
        return
    ranked = pipeline.detector.evaluator is not None  # the workers rank as this pipeline does
    tasks = [(pairs[i:i + PAIRS_PER_TASK], request, ranked) for i in range(0, len(pairs), PAIRS_PER_TASK)]
    for part in pool.map(tasks, _score_task):
        yield from part


_SCORER: dict = {}


def _init_scorer(workers: EvalWorkers) -> None:
    """A worker's pipelines (ranking with the checkpoint's evaluator and without) and dataset, loaded once."""
    from model.sampling.default_checkpoint import resolve_checkpoint

    detector = Detector.from_checkpoint(resolve_checkpoint(workers.checkpoint), device=workers.device)
    plain = copy.copy(detector)
    plain.evaluator = None
    dataset = workers.open_dataset(*workers.open_args, **dict(workers.open_kwargs))
    _SCORER.update(pipelines={True: Pipeline(detector), False: Pipeline(plain)}, dataset=dataset, cache={})


def _score_task(task: tuple[list[EvalPair], DetectRequest, bool]) -> list[tuple[dict, dict, dict]]:
    pairs, request, ranked = task
    pipeline = _SCORER["pipelines"][ranked]
    return [score_pair(pipeline, _SCORER["dataset"], pair, request, _SCORER["cache"]) for pair in pairs]


def _absent_records(pipeline: Pipeline, dataset: Dataset, pairs: list[EvalPair], k: int, seed: int) -> list[dict[str, Any]]:
    """Each evaluated scene grounded with ``k`` prompts that name none of its objects (from the other scenes' prompts)."""
    scenes = list(dict.fromkeys(p.scene_id for p in pairs))
    prompts = {sid: list(dataset.load_prompts(sid) or []) for sid in scenes}
    draws = absent_draws([p for ps in prompts.values() for p in ps], list(prompts.items()), k, seed)
    out = []
    for sid in tqdm(scenes, desc="absent prompts", unit="scene", file=sys.stderr, disable=not sys.stderr.isatty()):
        points = dataset.load_points(sid) if draws[sid] else None
        for prompt in draws[sid]:
            out.append({"scene": sid, "prompt": prompt, **pipeline.ground(points, prompt).to_json()})
    return out
