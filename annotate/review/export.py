"""Export reviewed grasps: a Grasp-Anything-6D folder with exactly the accepted ones, plus ``review.json``.

The folder is written under a temporary name beside ``out`` and renamed when complete, so an
interrupted export never leaves a half-written dataset that looks finished. The scene files (points, masks, prompts) are rewritten from the lifted dataset (byte-identical); each
object's ``grasp/`` file holds the grasps whose current status is ``accepted`` (and, when asked,
the untouched ``auto_ok`` ones), with the poses exactly as the store holds them. Grasps a person
accepted that cannot be written (no depth, wider than the gripper) are listed in ``review.json``
as ``not_exported`` instead of silently vanishing.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from annotate.review.review_store import ACCEPTED, AUTO_OK, AUTO_REJECTED, REJECTED, ReviewStore
from model.io import ga6d_io
from model.io.atomic import _UMASK, write_atomic
from model.errors import InputError
from model.geometry.grasp import MAX_WIDTH


@dataclass
class ExportReport:
    scenes: int
    grasps: int
    not_exported: int


def export_reviewed(store: ReviewStore, data: str | os.PathLike, out: str | os.PathLike, *, include_auto_ok: bool = False,
                    include_all: bool = False) -> ExportReport:
    """Write ``out`` from the lifted dataset ``data`` and the decisions in ``store``.

    ``include_all``: every grasp with a valid pose, rejected ones too, so ``review.json`` carries every
    decision to a store made from the export (``lgrasp6d review --init OUT`` restores them: a lossless round trip).
    Each exported grasp's record names its row in the exported file (``exported_index``).
    """
    data, out = Path(data), Path(out)
    if out.resolve() == data.resolve():
        raise InputError("--out must be a new folder, not the lifted dataset itself")
    if out.exists() and any(out.iterdir()):
        raise InputError(f"{out} already exists and is not empty; export to a new folder")
    out.parent.mkdir(parents=True, exist_ok=True)
    final, out = out, Path(tempfile.mkdtemp(prefix=f".{out.name}.partial-", dir=out.parent))
    try:
        report = _write_export(store, data, out, include_auto_ok, include_all)
        os.chmod(out, 0o777 & ~_UMASK)  # mkdtemp makes 0700
        if final.exists():
            final.rmdir()  # empty (checked above)
        os.replace(out, final)  # the export appears complete or not at all
    except BaseException:
        shutil.rmtree(out, ignore_errors=True)
        raise
    return report


def _write_export(store: ReviewStore, data: Path, out: Path, include_auto_ok: bool, include_all: bool = False) -> ExportReport:
    dataset = ga6d_io.Dataset(data)
    keep = {ACCEPTED, AUTO_OK} if include_auto_ok else {ACCEPTED}
    if include_all:
        keep = {ACCEPTED, AUTO_OK, REJECTED, AUTO_REJECTED}
    by_object: dict[tuple[str, int], list] = defaultdict(list)
    records, skipped = [], 0
    for g in store.grasps():
        record = {
            "scene": g.scene, "object": g.obj, "index": g.idx, "status": g.status, "reason": g.reason,
            "reviewer": g.reviewer, "time": g.at,
        }
        if g.status in keep:
            if g.reason in ("no_depth", "too_wide") or not 0 < g.width <= MAX_WIDTH:
                record["not_exported"] = f"{g.reason or 'width'}: no valid gripper pose to write"
                skipped += 1
            else:
                record["exported_index"] = len(by_object[(g.scene, g.obj)])
                by_object[(g.scene, g.obj)].append(g)
        records.append(record)
    scenes = sorted({g.scene for g in store.grasps()})
    total = 0
    for sid in scenes:
        if sid not in dataset:
            raise InputError(f"the store names scene {sid!r}, which {data} does not hold: wrong --data?")
        points = dataset.load_points(sid)
        if points is None:
            raise InputError(f"scene {sid} has no point cloud in {data}")
        for i in sorted(dataset.files(sid).masks):
            ga6d_io.write_mask(out, sid, i, dataset.load_mask(sid, i))
        prompts = dataset.load_prompts(sid)
        if prompts:
            ga6d_io.write_prompts(out, sid, prompts)
        objects = {obj for (s, obj) in by_object if s == sid}
        for obj in sorted(objects):
            kept = by_object[(sid, obj)]
            ga6d_io.write_grasps(out, sid, obj, np.stack([g.pose for g in kept]), np.array([g.width for g in kept]))
            total += len(kept)
        ga6d_io.write_points(out, sid, points)
    payload = json.dumps({"include_auto_ok": include_auto_ok or include_all, "include_all": include_all, "grasps": records},
                         indent=1).encode()
    write_atomic(out / "review.json", lambda fh: fh.write(payload))
    return ExportReport(len(scenes), total, skipped)
