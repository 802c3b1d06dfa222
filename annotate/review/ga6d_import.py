"""Bring a Grasp-Anything-6D dataset's own grasp labels into a review store (``lgrasp6d review --init``).

A user who has Grasp-Anything-6D itself has 6-D grasps, clouds, masks and prompts, but no 2D source
and no dense depth: every grasp file becomes one object's rows in the review store (machine status
``auto_ok``: no filter ran; the dataset's labels are what is reviewed), each with its doubt from the
cloud alone (:func:`annotate.doubt.doubt_features.grasp_features` over the cloud's points, the
object's mask and normals; no rectangles, so ``duplicate_2d`` is missing), and, when asked, the
detector's opinion (:class:`annotate.doubt.model_opinion.ModelOpinion`): fitted on planted 6-D errors
(``benchmarks/bench_review_import.py``), its two parts took weights of -0.06 and -0.04 beside the
cloud's, so the shipped cloud model leaves them out and asking for them only keeps the parts.

Real datasets hold truncated and empty files, and grasp files whose cloud is missing: each such file
is reported and the import goes on. A grasp file whose object has no mask is imported unscored
(``doubt`` null: it comes last in the queue and counts as an even chance of being wrong).

A folder written by ``lgrasp6d export`` carries its decisions in ``review.json``: they are restored on
the grasps they were made on (by their rows in the exported files; reviewer and time kept), so import,
decide, export, import keeps every decision.

The import is idempotent and resumable: each scene's files (names, sizes, times) and the doubt
settings are recorded in the store when its grasps are written, and a re-run skips the scenes whose
record matches; a changed scene is written again, its decisions kept (:meth:`ReviewStore.put_lifted`).
Workers compute, the caller alone writes the store, scene by scene in order.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from annotate.doubt.doubt import Doubt, DoubtModel
from annotate.doubt.doubt_features import LazyNormals, grasp_features, point_labels
from annotate.review.review_store import ACCEPTED, REJECTED, ReviewError, ReviewStore, doubt_rows
from model.errors import LGrasp6DError
from model.executors import choose, run_ordered
from model.io import ga6d_io

if TYPE_CHECKING:  # torch is imported only when the model's opinion is asked for
    from annotate.doubt.model_opinion import ModelOpinion

META_PREFIX = "import:"
# fitted by benchmarks/bench_review_import.py --fit on planted 6-D errors of ga6d-style scenes
CLOUD_WEIGHTS = Path(__file__).resolve().parents[1] / "doubt" / "doubt_weights_cloud.json"
CHUNK = 4  # scenes per worker task


@dataclass
class ObjectRows:
    """One grasp file's grasps, ready for the store (``doubts``: :func:`doubt_rows`; None: unscored)."""

    obj: int
    poses: np.ndarray
    widths: np.ndarray
    doubts: list[tuple[float, str, str]] | None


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
    restored: int = 0  # decisions carried over from an export's review.json
    problems: list[dict] = field(default_factory=list)  # {"file", "reason"}

    def to_json(self) -> dict:
        return {"scenes": self.scenes, "written": self.written, "resumed": self.resumed, "grasps": self.grasps,
                "unscored": self.unscored, "restored": self.restored, "problems": self.problems}


def exported_decisions(root: Path) -> dict:
    """The decisions an export (``lgrasp6d export``) recorded in ``ROOT/review.json``, by the grasps' rows in its
    files: ``{(scene, object): {row: (status, reviewer, time)}}``, and under ``"machine"`` the filters' reasons of
    the grasps they rejected; empty when there is none or it is not ours."""
    path = root / "review.json"
    try:
        doc = json.loads(path.read_text())
        records = doc["grasps"]
    except (OSError, ValueError, KeyError, TypeError):
        return {}
    out: dict = {"machine": {}}  # also {"machine": {scene: {(object, row): the filters' reason}}}
    for r in records if isinstance(records, list) else []:
        try:
            if r.get("exported_index") is None:
                continue
            scene, obj, row = str(r["scene"]), int(r["object"]), int(r["exported_index"])
            if r.get("reason"):  # the machine's verdict travels with the grasp
                out["machine"].setdefault(scene, {})[(obj, row)] = str(r["reason"])
            if r.get("status") in (ACCEPTED, REJECTED):
                out.setdefault((scene, obj), {})[row] = (
                    r["status"], str(r.get("reviewer") or "imported"), None if r.get("time") is None else float(r["time"]))
        except (AttributeError, KeyError, TypeError, ValueError):
            continue
    return out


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
        out.objects.append(ObjectRows(obj, poses, widths, doubt_rows(doubts_of(parts, model))))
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


def _work(task: tuple[Sequence[str], str]) -> list[SceneImport]:
    """A few scenes read and scored (a task: scene ids and the settings), numpy on one thread as one worker a core."""
    from threadpoolctl import threadpool_limits

    sids, settings = task
    with threadpool_limits(1):  # the caller's own limits come back after the task (the local executor runs here)
        return [read_scene(_WORKER["dataset"], sid, _WORKER["opinion"], _WORKER["model"], settings) for sid in sids]


def _opinion(checkpoint: str | None) -> ModelOpinion:
    from annotate.doubt.model_opinion import ModelOpinion
    from model.sampling.default_checkpoint import resolve_checkpoint
    from model.sampling.detector import Detector
    from model.sampling.pipeline import Pipeline

    return ModelOpinion(Pipeline(Detector.from_checkpoint(resolve_checkpoint(checkpoint), device="cpu")))


def load_cloud_model() -> DoubtModel:
    """The doubt model fitted for cloud-only parts (6-D labels without a 2D source), else the lifting one."""
    from annotate.doubt.doubt import WEIGHTS_FILE, load

    return load(CLOUD_WEIGHTS if CLOUD_WEIGHTS.is_file() else WEIGHTS_FILE)


def import_dataset(root: str | Path, store: ReviewStore, *, clouds: str | Path | None = None, with_model: bool = False,
                   checkpoint: str | None = None, workers: int = 1, weights: str | None = None,
                   progress: Callable[[int], None] | None = None, executor: str | None = None,
                   address: str | None = None) -> ImportReport:
    """Import every scene's grasp files of ``root`` into ``store`` (see the module docstring); a report of what was done.

    ``executor`` (:mod:`model.executors`: local, processes, ray; default processes for several workers) runs the
    scenes' reading and scoring; the results come back in order and this process alone writes the store."""
    if with_model:
        from model.sampling.default_checkpoint import resolve_checkpoint

        checkpoint = str(resolve_checkpoint(checkpoint))  # a missing model is the caller's error, before any work
    if store.progress()["total"] and not store.count(
            f"SELECT COUNT(*) FROM meta WHERE key LIKE '{META_PREFIX}%'"):
        raise ReviewError(f"{store.path} holds grasps that no dataset import wrote (lifted by `lgrasp6d lift`?); "
                          "import into a store of its own (--store)")
    dataset = ga6d_io.Dataset(root, clouds)
    report = ImportReport(problems=[{"file": p.file, "reason": p.reason} for p in dataset.open_problems + dataset.name_problems()])
    model_name = (Path(weights).name if weights else "cloud") + (f"+model:{checkpoint or 'default'}" if with_model else "")
    settings = f"ga6d-import/1 {model_name}"
    todo = []
    for sid in dataset.scene_ids():
        if not dataset.files(sid).grasps:
            continue
        report.scenes += 1
        kept = _kept_record(store, sid)
        if kept is not None and kept[0] == scene_record(dataset, sid, settings):
            report.resumed += 1
            report.problems.extend(kept[1])  # a resumed scene's problems are still its problems
            if progress:
                progress(1)
            continue
        todo.append(sid)
    earlier = exported_decisions(Path(root))
    for done in _results(str(root), None if clouds is None else str(clouds), todo, settings, checkpoint, with_model,
                         workers, weights, executor, address):
        _write_scene(store, done, earlier, report)
        if progress:
            progress(1)
    return report


def _kept_record(store: ReviewStore, sid: str) -> tuple[str, list[dict]] | None:
    """A scene's import record as the store keeps it: its files' digest and the problems met then."""
    value = store.get_meta(META_PREFIX + sid)
    if value is None:
        return None
    try:
        doc = json.loads(value)
        return str(doc["record"]), list(doc["problems"])
    except (ValueError, KeyError, TypeError):
        return None  # not ours: the scene is imported again


def _write_scene(store: ReviewStore, done: SceneImport, earlier: dict, report: ImportReport) -> None:
    """One scene's rows into the store (the driver alone writes), an export's decisions restored, its record kept."""
    machine = earlier.get("machine", {}).get(done.scene, {})
    objects = [(r.obj, r.poses, r.widths, [machine.get((r.obj, k)) for k in range(len(r.widths))], r.doubts)
               for r in done.objects]
    problems = list(done.problems)
    try:
        store.put_objects(done.scene, objects)
    except ReviewError as exc:  # an object shrank below grasps someone decided: keep everything as it was
        report.problems.extend(problems + [{"file": done.scene, "reason": f"not re-imported: {exc}"}])
        return
    present = {r.obj for r in done.objects}
    for obj in store.objects(done.scene):
        if obj not in present:
            problems.append({"file": f"{done.scene} object {obj}",
                             "reason": "its grasp file is gone or unreadable: the grasps imported earlier stay in the store"})
    for rows in done.objects:
        report.grasps += len(rows.widths)
        report.unscored += 0 if rows.doubts is not None else len(rows.widths)
        for idx, (status, reviewer, at) in sorted(earlier.get((done.scene, rows.obj), {}).items()):
            if idx < len(rows.widths) and not store.ever_decided(done.scene, rows.obj, idx):  # an undo stays undone
                store.decide(done.scene, rows.obj, [idx], status, reviewer, at=at)
                report.restored += 1
    report.problems.extend(problems)
    store.set_meta(META_PREFIX + done.scene, json.dumps({"record": done.record, "problems": problems}))
    report.written += 1


def _results(root: str, clouds: str | None, todo: list[str], settings: str, checkpoint: str | None, with_model: bool,
             workers: int, weights: str | None, executor: str | None = None, address: str | None = None
             ) -> Iterator[SceneImport]:
    """Each scene's import, in ``todo``'s order, computed here, by worker processes or on Ray (:mod:`model.executors`)."""
    chunks = [(todo[i:i + CHUNK], settings) for i in range(0, len(todo), CHUNK)]
    try:
        for part in run_ordered(chunks, _work, init=_init_worker, init_args=(root, clouds, checkpoint, with_model, weights),
                                executor=choose(executor, workers), workers=workers, address=address):
            yield from part
    finally:
        _WORKER.clear()


def review_store_for(root: str | Path, store: str | Path | None = None) -> ReviewStore:
    """The review store of a Grasp-Anything-6D folder's own grasps (``store``, else ``ROOT/review.sqlite``), made or
    brought up to date from the folder's grasp files with cloud-only doubts (a resumed import; progress on stderr)."""
    from tqdm import tqdm

    from annotate.review.review_store import default_store_path

    path = Path(store) if store is not None else default_store_path(root)
    opened = ReviewStore(path, create=True)
    dataset = ga6d_io.Dataset(root)  # an interrupted first import resumes; an unchanged dataset costs a stat per file
    total = sum(1 for s in dataset.scene_ids() if dataset.files(s).grasps)
    if not total:
        raise LGrasp6DError(f"{root} has no grasp files (grasp/) to review")
    with tqdm(total=total, unit="scene", desc=f"importing the grasps into {path.name}") as bar:
        report = import_dataset(root, opened, with_model=False, progress=bar.update)
    for p in report.problems[:20]:
        print(f"  problem: {p['file']}: {p['reason']}")
    if len(report.problems) > 20:
        print(f"  ... and {len(report.problems) - 20} more problems (`lgrasp6d review --init {root}` lists them all)")
    return opened
