"""``lgrasp6d lift``: a Grasp-Anything 2D folder + depth maps -> a Grasp-Anything-6D folder and a review store.

Per scene: read the 2D files, lift (:mod:`annotate.lift.lift`), filter (:mod:`annotate.lift.grasp_filters`) and
score every lifted grasp's doubt (:mod:`annotate.doubt.scene_doubt`, with the model's opinion when a checkpoint is
given); then this process writes the masks, the passing grasps, the prompts, every lifted grasp and its doubt into
the review store, and the point cloud *last*: a scene whose ``pc/`` file exists and whose grasps have doubt scores
is finished, so a re-run skips it (resumable), a killed run redoes only the scene it was in, and a
re-run over a store lifted before doubts existed scores its scenes (decisions are kept).

The lifting and scoring run in tasks of a few scenes on an executor (:mod:`model.executors`: here, worker
processes, or Ray actors across machines), each worker loading the model once; the results come back in scene order
and this process alone writes, so the files and the store are the same for any number of workers.
``shard=(i, n)`` keeps the scenes whose sorted position is ``i`` modulo ``n``, for machines that split one dataset
by hand without a cluster.
"""

from __future__ import annotations

import os
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from PIL import Image
from tqdm import tqdm

from annotate.lift.ga2d_io import GA2DDataset
from annotate.lift.grasp_filters import filter_scene
from annotate.lift.lift import LiftedScene, lift_geometry
from annotate.doubt.doubt import Doubt
from annotate.doubt.model_opinion import OpinionSource
from annotate.review.review_store import ReviewStore, default_store_path
from annotate.doubt.scene_doubt import score_scene
from model.executors import choose, run_ordered
from model.io import ga6d_io
from model.errors import DatasetError, InputError, LGrasp6DError
from model.io.npy import loads_npy

MAX_DEPTH_BYTES = 64 * 1024 * 1024
SCENES_PER_TASK = 2  # scenes a worker lifts per task (about 1 s without the model's opinion, 5 s with it)


@dataclass
class LiftReport:
    lifted: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    failed: list[tuple[str, str]] = field(default_factory=list)
    reasons: Counter = field(default_factory=Counter)

    def summary(self) -> str:
        kept = self.reasons.get("passed", 0)
        dropped = ", ".join(f"{k} {v}" for k, v in sorted(self.reasons.items()) if k != "passed") or "none"
        lines = [
            f"lifted {len(self.lifted)} scenes, skipped {len(self.skipped)} already lifted, {len(self.failed)} failed",
            f"grasps kept {kept}; dropped: {dropped}",
        ]
        lines += [f"  failed {sid}: {why}" for sid, why in self.failed]
        return "\n".join(lines)


def parse_shard(text: str) -> tuple[int, int]:
    """``"I/N"`` -> (I, N) with 0 <= I < N."""
    try:
        i, n = (int(p) for p in text.split("/"))
    except ValueError:
        raise InputError(f"--shard must be I/N with integers, e.g. 0/4, got {text!r}") from None
    if n < 1 or not 0 <= i < n:
        raise InputError(f"--shard {text}: need 0 <= I < N")
    return i, n


def load_depth_map(folder: Path, scene_id: str) -> np.ndarray:
    """``{scene}.npy`` (float metres) or ``{scene}.png`` (16-bit millimetres) -> float64 metres."""
    npy, png = folder / f"{scene_id}.npy", folder / f"{scene_id}.png"
    if npy.is_file():
        if npy.stat().st_size > MAX_DEPTH_BYTES:
            raise DatasetError(str(npy), "depth map is implausibly large")
        arr = loads_npy(npy.read_bytes(), str(npy))
        if arr.ndim != 2 or arr.dtype.kind != "f":
            raise DatasetError(str(npy), f"depth must be a float (H, W) array in metres, got {arr.dtype} {arr.shape}")
        return arr.astype(np.float64)
    if png.is_file():
        try:
            with Image.open(png) as img:
                arr = np.asarray(img)
        except OSError as exc:
            raise DatasetError(str(png), f"not a readable PNG ({exc})") from None
        if arr.ndim != 2 or arr.dtype not in (np.uint16, np.int32, np.uint8):
            raise DatasetError(str(png), f"depth PNG must be one 16-bit channel in millimetres, got {arr.dtype} {arr.shape}")
        return arr.astype(np.float64) / 1000.0
    raise DatasetError(str(folder / scene_id), "no depth map (.npy in metres or 16-bit .png in millimetres)")


def _lift_one(src: str, depth_dir: str, scene_id: str) -> LiftedScene:
    ds = GA2DDataset(src)
    scene = ds.load_scene(scene_id)
    if scene.image is None:
        raise DatasetError(f"image/{scene_id}.jpg", "missing image")
    if not scene.rects:
        raise DatasetError(f"grasp_label_positive/{scene_id}_*.pt", "no grasp labels")
    depth = load_depth_map(Path(depth_dir), scene_id)
    prompts = scene.prompts or []
    return filter_scene(lift_geometry(scene_id, scene.image, depth, scene.masks, scene.rects, prompts))


def _write(out: Path, store: ReviewStore, lifted: LiftedScene, doubts: dict[int, list[Doubt]]) -> Counter:
    reasons: Counter = Counter()
    for i, mask in lifted.masks.items():
        ga6d_io.write_mask(out, lifted.id, i, mask)
    for i, obj in lifted.objects.items():
        ok = obj.passed()
        ga6d_io.write_grasps(out, lifted.id, i, obj.poses[ok], obj.widths[ok])
        store.put_lifted(lifted.id, i, np.nan_to_num(obj.poses), np.nan_to_num(obj.widths), obj.reasons, doubts[i])
        reasons.update("passed" if r is None else r for r in obj.reasons)
    if lifted.prompts:
        ga6d_io.write_prompts(out, lifted.id, lifted.prompts)
    ga6d_io.write_points(out, lifted.id, lifted.points)  # last: marks the scene as done
    return reasons


def lift_dataset(
    src: str | os.PathLike,
    out: str | os.PathLike,
    *,
    depth_dir: str | os.PathLike | None = None,
    store_path: str | os.PathLike | None = None,
    workers: int = 1,
    shard: tuple[int, int] = (0, 1),
    progress: bool = True,
    opinion: OpinionSource | None = None,
    executor: str | None = None,
    address: str | None = None,
) -> LiftReport:
    """Lift every (shard's) scene of ``src`` into ``out``; see the module docstring.

    ``opinion``: the detector whose evaluator and samples join the doubt score, loaded once by each worker (None:
    the cloud's parts only). ``executor`` (local, processes, ray; default processes for several ``workers``) and
    ``address`` (a running Ray cluster) say where the scenes are lifted.
    """
    src, out = Path(src), Path(out)
    dataset = GA2DDataset(src)
    depth = Path(depth_dir) if depth_dir is not None else src / "depth"
    if not depth.is_dir():
        raise InputError(
            f"no depth maps: {depth} does not exist. Give --depth DIR with {{scene}}.npy (metres) or {{scene}}.png "
            "(16-bit millimetres) per image; no depth model is run unless you provide one"
        )
    if workers < 1:
        raise InputError(f"--workers must be at least 1, got {workers}")
    executor = choose(executor, workers)
    ids = [s for k, s in enumerate(dataset.scene_ids()) if k % shard[1] == shard[0]]
    out.mkdir(parents=True, exist_ok=True)
    store = ReviewStore(store_path or default_store_path(out), create=True)
    report = LiftReport()
    done = set(store.scenes(scored=True))  # a scene lifted before doubts is lifted again to score it
    todo = []
    for sid in ids:
        ((report.skipped if (out / "pc" / f"{sid}.npy").is_file() and sid in done else todo)).append(sid)
    tasks = [todo[i:i + SCENES_PER_TASK] for i in range(0, len(todo), SCENES_PER_TASK)]
    bar = tqdm(total=len(todo), desc="lifting", unit="scene", disable=not progress)
    try:
        for part in run_ordered(tasks, _lift_task, init=_init_lifter, init_args=(str(src), str(depth), opinion),
                                executor=executor, workers=workers, address=address):
            for sid, result in part:
                if isinstance(result, str):
                    report.failed.append((sid, result))
                else:
                    report.reasons.update(_write(out, store, *result))
                    report.lifted.append(sid)
                bar.update(1)
    finally:
        bar.close()
        store.close()
        _LIFTER.clear()
    return report


_LIFTER: dict = {}


def _init_lifter(src: str, depth: str, opinion: OpinionSource | None) -> None:
    """A worker's state, made once: the folders, and the model when its opinion is asked for."""
    _LIFTER.update(src=src, depth=depth, opinion=None if opinion is None else opinion.load())


def _lift_task(sids: Sequence[str]) -> list[tuple[str, tuple[LiftedScene, dict[int, list[Doubt]]] | str]]:
    """A few scenes lifted and scored: each the lifted scene and its doubts, or the reason it failed (one bad
    scene never stops the run). numpy on one thread, as one worker a core."""
    from threadpoolctl import threadpool_limits

    out = []
    with threadpool_limits(1):  # the caller's own limits come back after the task (the local executor runs here)
        for sid in sids:
            try:
                lifted = _lift_one(_LIFTER["src"], _LIFTER["depth"], sid)
                out.append((sid, (lifted, score_scene(lifted, _LIFTER["opinion"]))))
            except LGrasp6DError as exc:
                out.append((sid, str(exc)))
    return out
