"""Bring a Grasp-Anything-6D dataset's own grasp labels into a review store (``lgrasp6d review --init``).

A user who has Grasp-Anything-6D itself has 6-D grasps, clouds, masks and prompts, but no 2D source
and no dense depth: every grasp file becomes one object's rows in the review store (machine status
``auto_ok``: no filter ran; the dataset's labels are what is reviewed), each with its doubt from the
cloud alone (:func:`annotate.doubt.doubt_features.grasp_features` over the cloud's points, the
object's mask and normals; no rectangles, so ``duplicate_2d`` is missing) plus the detector's
opinion when one is loaded (:class:`annotate.doubt.model_opinion.ModelOpinion`).

Real datasets hold truncated and empty files, and grasp files whose cloud is missing: each such file
is reported and the import goes on. A grasp file whose object has no mask is imported unscored
(``doubt`` null: it comes last in the queue and counts as an even chance of being wrong).

The import is idempotent and resumable: each scene's files (names, sizes, times) and the doubt
settings are recorded in the store when its grasps are written, and a re-run skips the scenes whose
record matches; a changed scene is written again, its decisions kept (:meth:`ReviewStore.put_lifted`).
Workers compute, the caller alone writes the store, scene by scene in order.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from annotate.doubt.doubt import Doubt, DoubtModel
from annotate.doubt.doubt_features import LazyNormals, grasp_features, point_labels
from annotate.doubt.model_opinion import ModelOpinion
from annotate.review.review_store import ReviewStore
from model.errors import LGrasp6DError
from model.io import ga6d_io

META_PREFIX = "import:"
CHUNK = 4  # scenes per worker task


@dataclass
class ObjectRows:
    """One grasp file's grasps, ready for the store (``doubts`` None: unscored)."""

    obj: int
    poses: np.ndarray
    widths: np.ndarray
    doubts: list[Doubt] | None


@dataclass
class SceneImport:
    """What one scene contributes: its objects' rows, the problems met, and the record a resume compares."""

    scene: str
    objects: list[ObjectRows] = field(default_factory=list)
    problems: list[dict] = field(default_factory=list)
    record: str = ""


@dataclass
class ImportReport:
    scenes: int = 0  # scenes with grasp files
    written: int = 0  # scenes written this run
    resumed: int = 0  # scenes skipped: already imported with the same files and settings
    grasps: int = 0  # grasps written this run
    unscored: int = 0  # of them, without a doubt
    problems: list[dict] = field(default_factory=list)  # {"file", "reason"}

    def to_json(self) -> dict:
        return {"scenes": self.scenes, "written": self.written, "resumed": self.resumed, "grasps": self.grasps,
                "unscored": self.unscored, "problems": self.problems}


def scene_record(dataset: ga6d_io.Dataset, sid: str, settings: str) -> str:
    """A digest of a scene's files (kind, name, size and time or CRC) and the doubt settings."""
    files = dataset.files(sid)
    parts = [("pc", files.pc), ("grasp_prompt", files.prompts)] + [("pc_mask", n) for n in files.masks.values()] \
        + [("grasp", n) for n in files.grasps.values()]
    rows = sorted((k, n, dataset.stamp(k, n)) for k, n in parts if n is not None and k in dataset.kinds)
    return hashlib.sha1(json.dumps([settings, rows]).encode()).hexdigest()


def read_scene(dataset: ga6d_io.Dataset, sid: str, opinion: ModelOpinion | None, model: DoubtModel | None,
               settings: str) -> SceneImport:
    """One scene's grasp files with their doubts; each unreadable file is a problem, never an exception."""
    out = SceneImport(sid, record=scene_record(dataset, sid, settings))
    files = dataset.files(sid)
    if not files.grasps:
        return out

    def problem(kind: str, name: str, reason: str) -> None:
        out.problems.append({"file": dataset.label(kind, name), "reason": reason})

    points = None
    if files.pc is None:
        for name in files.grasps.values():
            problem("grasp", name, f"no cloud pc/{sid}.npy in this dataset: not imported")
        return out
    try:
        points = dataset.load_points(sid)
    except LGrasp6DError as exc:
        reason = str(exc)
        for name in files.grasps.values():
            problem("grasp", name, f"its cloud cannot be read ({reason}): not imported")
        return out
    n = len(points)
    masks: dict[int, np.ndarray] = {}
    for obj, name in sorted(files.masks.items()):
        try:
            masks[obj] = dataset.load_mask(sid, obj, n)
        except LGrasp6DError as exc:
            problem("pc_mask", name, str(exc))
    prompts: list[str] = []
    if files.prompts is not None:
        try:
            prompts = dataset.load_prompts(sid) or []
        except LGrasp6DError as exc:
            problem("grasp_prompt", files.prompts, f"{exc} (the model's opinion is left out for this scene)")
    xyz = points[:, :3]
    labels = normals = None
    for obj, name in sorted(files.grasps.items()):
        try:
            g = dataset.load_grasps(sid, obj)
        except LGrasp6DError as exc:
            problem("grasp", name, f"{exc}: not imported")
            continue
        poses, widths = np.asarray(g.poses, float), np.asarray(g.widths, float)
        if obj not in masks or model is None:
            if obj not in masks:
                problem("grasp", name, f"no mask pc_mask/{sid}_{obj}.npy: imported without a doubt score")
            out.objects.append(ObjectRows(obj, poses, widths, None))
            continue
        if labels is None:
            labels, normals = point_labels(n, masks), LazyNormals(xyz)
        parts = cloud_parts(xyz, labels, normals, obj, poses, widths)
        prompt = prompts[obj] if obj < len(prompts) else ""
        if opinion is not None and prompt.strip() and len(widths):
            parts.update(opinion.score(points, prompt, poses, widths))
        else:
            parts.update(evaluator=np.full(len(widths), np.nan), agreement=np.full(len(widths), np.nan))
        out.objects.append(ObjectRows(obj, poses, widths, doubts_of(parts, model)))
    return out


def cloud_parts(xyz: np.ndarray, labels: np.ndarray, normals: np.ndarray, obj: int, poses: np.ndarray,
                widths: np.ndarray) -> dict[str, np.ndarray]:
    """The cloud-only doubt parts of one object's grasps (no dense surface, no rectangles)."""
    parts = grasp_features(xyz, labels, normals, obj, poses, widths, None)
    parts["duplicate_2d"] = np.full(len(widths), np.nan)
    return parts


def doubts_of(parts: dict[str, np.ndarray], model: DoubtModel) -> list[Doubt]:
    """One :class:`Doubt` per grasp from its parts."""
    m = len(next(iter(parts.values()))) if parts else 0
    if m == 0:
        return []
    scores, reasons = model.score(parts), model.reasons(parts)
    return [Doubt(float(scores[j]), {k: round(float(v[j]), 6) for k, v in parts.items()}, reasons[j]) for j in range(m)]


# -- workers ---------------------------------------------------------------------------------------
_WORKER: dict = {}


def _init_worker(root: str, clouds: str | None, checkpoint: str | None, with_model: bool, weights: str | None) -> None:
    from annotate.doubt.doubt import load

    _WORKER["dataset"] = ga6d_io.Dataset(root, clouds)
    _WORKER["model"] = load(Path(weights)) if weights else load_cloud_model()
    _WORKER["opinion"] = _opinion(checkpoint) if with_model else None


def _work(sids: Sequence[str], settings: str) -> list[SceneImport]:
    return [read_scene(_WORKER["dataset"], sid, _WORKER["opinion"], _WORKER["model"], settings) for sid in sids]


def _opinion(checkpoint: str | None) -> ModelOpinion:
    from model.sampling.default_checkpoint import load_detector
    from model.sampling.pipeline import Pipeline

    return ModelOpinion(Pipeline(load_detector(checkpoint)))


def load_cloud_model() -> DoubtModel:
    """The doubt model fitted for cloud-only parts (6-D labels without a 2D source), else the lifting one."""
    from annotate.doubt.doubt import WEIGHTS_FILE, load

    cloud = WEIGHTS_FILE.with_name("doubt_weights_cloud.json")
    return load(cloud if cloud.is_file() else WEIGHTS_FILE)


def import_dataset(root: str | Path, store: ReviewStore, *, clouds: str | Path | None = None, with_model: bool = True,
                   checkpoint: str | None = None, workers: int = 1, weights: str | None = None,
                   progress: Callable[[int], None] | None = None) -> ImportReport:
    """Import every scene's grasp files of ``root`` into ``store`` (see the module docstring); a report of what was done."""
    dataset = ga6d_io.Dataset(root, clouds)
    report = ImportReport(problems=[{"file": p.file, "reason": p.reason} for p in dataset.open_problems + dataset.name_problems()])
    model_name = (Path(weights).name if weights else "cloud") + (f"+model:{checkpoint or 'default'}" if with_model else "")
    settings = f"ga6d-import/1 {model_name}"
    todo = []
    for sid in dataset.scene_ids():
        if not dataset.files(sid).grasps:
            continue
        report.scenes += 1
        if store.get_meta(META_PREFIX + sid) == scene_record(dataset, sid, settings):
            report.resumed += 1
            if progress:
                progress(1)
            continue
        todo.append(sid)
    for done in _results(str(root), None if clouds is None else str(clouds), todo, settings, checkpoint, with_model,
                         workers, weights):
        for rows in done.objects:
            store.put_lifted(done.scene, rows.obj, rows.poses, rows.widths, [None] * len(rows.widths), rows.doubts)
            report.grasps += len(rows.widths)
            report.unscored += 0 if rows.doubts is not None else len(rows.widths)
        report.problems.extend(done.problems)
        store.set_meta(META_PREFIX + done.scene, done.record)
        report.written += 1
        if progress:
            progress(1)
    return report


def _results(root: str, clouds: str | None, todo: list[str], settings: str, checkpoint: str | None, with_model: bool,
             workers: int, weights: str | None) -> Iterator[SceneImport]:
    """Each scene's import, in ``todo``'s order, computed here or by ``workers`` processes."""
    if not todo:
        return
    args = (root, clouds, checkpoint, with_model, weights)
    if workers <= 1:
        _init_worker(*args)
        for sid in todo:
            yield from _work([sid], settings)
        return
    import multiprocessing as mp

    chunks = [todo[i:i + CHUNK] for i in range(0, len(todo), CHUNK)]
    with ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"), initializer=_init_worker, initargs=args) as pool:
        for part in pool.map(_work, chunks, [settings] * len(chunks)):
            yield from part
