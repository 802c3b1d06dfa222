"""Planted 6-D grasp-label errors in any Grasp-Anything-6D folder, with the truth kept (``lgrasp6d plant-noise``).

A review queue is measured by how early it brings up the labels that are wrong; on a real dataset
nobody knows which those are, so errors are planted on purpose in a copy. Each kind is a way a
6-D label goes wrong in practice:

* ``other_object``: a grasp of another object of the scene (a label filed under the wrong object);
* ``off_object``: the grasp shifted 4-9 cm across its approach axis until it holds under a fifth
  of the object points it held (onto the table or a neighbour);
* ``turned``: turned 40-90 deg about the approach axis where that changes what the fingers span
  (the object's extent across the new closing axis at least 1.3x larger or smaller);
* ``width_small`` / ``width_large``: the opening 0.2-0.45x / 2-3x what it was (within the gripper);
* ``near_duplicate``: a copy of another of the object's grasps, moved 1-3 mm and turned 1-4 deg;
* ``approach_flipped``: the gripper turned 180 deg about its closing axis, so it reaches the same
  grip from the other side (through the object or the table).

Each grasp is planted with probability ``rate`` (the count per object rounded stochastically);
a planted grasp replaces a clean one in place, so grasp indices stay the dataset's. Every draw comes
from a generator seeded by ``(seed, the scene id)``, so the same seed gives the same bytes whatever
else the folder holds. Files that are not grasps are copied unchanged; a grasp file that cannot be
read is copied as it is and reported.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from model.errors import InputError, LGrasp6DError
from model.geometry.grasp import MAX_WIDTH
from model.geometry.gripper import needed_widths, points_in_closing_volume
from model.io import ga6d_io
from model.io.json_record import read_entries
from model.io.atomic import write_atomic

KINDS = ("other_object", "off_object", "turned", "width_small", "width_large", "near_duplicate", "approach_flipped")
TRUTH_FILE = "label_noise.json"
FORMAT = "lgrasp6d-grasp-noise/1"
OFF_OBJECT_M = (0.04, 0.09)
OFF_OBJECT_KEEP = 0.2  # an off-object grasp holds under this share of the object points it held
TURN_DEG = (40.0, 90.0)
TURN_CHANGE = 1.3
WIDTH_SMALL = (0.2, 0.45)
WIDTH_LARGE = (2.0, 3.0)
DUPLICATE_M = (0.001, 0.003)
DUPLICATE_DEG = (1.0, 4.0)
TRIES = 8
CENTRE_DEPTH = 0.155  # m from the grasp origin along the approach axis to the closing volume's centre


@dataclass(frozen=True)
class PlantedGrasp:
    """Grasp ``grasp`` of ``grasp/{scene}_{object}`` is wrong by ``kind``."""

    scene: str
    object: int
    grasp: int
    kind: str


@dataclass
class PlantReport:
    """What a run planted and what it could not read."""

    planted: list[PlantedGrasp] = field(default_factory=list)
    problems: list[dict] = field(default_factory=list)  # {"file", "reason"}
    scenes: int = 0
    grasps: int = 0


def check_rate(rate: float) -> float:
    if not 0.0 <= float(rate) <= 1.0:
        raise InputError(f"--rate must be in [0, 1], got {rate}")
    return float(rate)


def scene_rng(seed: int, scene: str) -> np.random.Generator:
    """The generator of one scene's planted errors: the run's seed and the scene id, nothing else."""
    key = int.from_bytes(hashlib.sha256(scene.encode()).digest()[:8], "little")
    return np.random.default_rng([int(seed), key])


def _rot_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _rot_axis(axis: np.ndarray, angle: float) -> np.ndarray:
    axis = axis / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def _centre(pose: np.ndarray) -> np.ndarray:
    return pose[:3, 3] + pose[:3, 2] * CENTRE_DEPTH


def _held(xyz: np.ndarray, pose: np.ndarray, width: float) -> int:
    return int(points_in_closing_volume(xyz, pose[None], np.array([width]))[0].sum())


def corrupt(kind: str, k: int, poses: np.ndarray, widths: np.ndarray, others: list[tuple[np.ndarray, np.ndarray]],
            own_xyz: np.ndarray | None, rng: np.random.Generator) -> tuple[np.ndarray, float] | None:
    """Grasp ``k`` of an object made wrong by ``kind``: ``(pose, width)``, or None when this grasp cannot be (the
    object has no other grasp to copy, no other object, no points to check a shift against, ...)."""
    pose, width = np.array(poses[k], float), float(widths[k])
    if kind == "other_object":
        pool = [(p, w) for p, w in others if len(w)]
        if not pool:
            return None
        p, w = pool[int(rng.integers(len(pool)))]
        j = int(rng.integers(len(w)))
        return np.array(p[j], float), float(w[j])
    if kind == "off_object":
        if own_xyz is None or not len(own_xyz):
            return None
        before = _held(own_xyz, pose, width)
        if before == 0:
            return None
        for _ in range(TRIES):
            phi, dist = rng.uniform(0, 2 * np.pi), rng.uniform(*OFF_OBJECT_M)
            move = dist * (np.cos(phi) * pose[:3, 0] + np.sin(phi) * pose[:3, 1])
            moved = pose.copy()
            moved[:3, 3] += move
            if _held(own_xyz, moved, width) < OFF_OBJECT_KEEP * before:
                return moved, width
        return None
    if kind == "turned":
        if own_xyz is None or not len(own_xyz):
            return None
        needed = needed_widths(own_xyz, pose[None])[0]
        for _ in range(TRIES):
            angle = np.radians(rng.uniform(*TURN_DEG)) * rng.choice([-1.0, 1.0])
            turned = pose.copy()
            turned[:3, :3] = pose[:3, :3] @ _rot_z(angle)
            after = needed_widths(own_xyz, turned[None])[0]
            if not (np.isfinite(needed) and np.isfinite(after)) or needed <= 0 or after <= 0:
                continue
            if max(after / needed, needed / after) >= TURN_CHANGE:
                return turned, width
        return None
    if kind in ("width_small", "width_large"):
        lo, hi = WIDTH_SMALL if kind == "width_small" else WIDTH_LARGE
        new = width * rng.uniform(lo, hi)
        if kind == "width_large":
            new = min(new, MAX_WIDTH)
            if new < 1.5 * width:  # already near the gripper's limit: not wide enough to be wrong
                return None
        return pose, float(new)
    if kind == "near_duplicate":
        if len(widths) < 2:
            return None
        j = int(rng.integers(len(widths) - 1))
        j += j >= k
        src = np.array(poses[j], float)
        axis = rng.normal(size=3)
        turned = src.copy()
        turned[:3, :3] = _rot_axis(axis, np.radians(rng.uniform(*DUPLICATE_DEG))) @ src[:3, :3]
        shift = rng.normal(size=3)
        turned[:3, 3] += shift / np.linalg.norm(shift) * rng.uniform(*DUPLICATE_M)
        return turned, float(widths[j])
    if kind == "approach_flipped":
        centre = _centre(pose)
        flipped = pose.copy()
        flipped[:3, :3] = pose[:3, :3] @ np.diag([1.0, -1.0, -1.0])  # 180 deg about the closing axis x
        flipped[:3, 3] = centre - flipped[:3, 2] * CENTRE_DEPTH
        return flipped, width
    raise InputError(f"unknown planted error kind {kind!r} ({', '.join(KINDS)})")


def plant_scene(scene: str, grasps: dict[int, ga6d_io.Grasps], points: np.ndarray | None, masks: dict[int, np.ndarray],
                rate: float, seed: int) -> tuple[dict[int, ga6d_io.Grasps], list[PlantedGrasp]]:
    """One scene's grasps with errors planted (objects in index order, grasps drawn without replacement)."""
    rng = scene_rng(seed, scene)
    out, planted = {}, []
    for obj in sorted(grasps):
        g = grasps[obj]
        poses, widths = np.array(g.poses, float), np.array(g.widths, float)
        m = len(widths)
        count = int(np.floor(rate * m + rng.random())) if m else 0
        chosen = rng.permutation(m)[:count]
        others = [(grasps[o].poses, grasps[o].widths) for o in sorted(grasps) if o != obj]
        own = None
        if points is not None and obj in masks and len(masks[obj]) == len(points):
            own = np.asarray(points[np.asarray(masks[obj], bool), :3], float)
        clean_poses, clean_widths = poses.copy(), widths.copy()  # copies and moves start from the clean labels
        for k in sorted(int(c) for c in chosen):
            for kind in rng.permutation(KINDS):  # the first kind that applies to this grasp
                made = corrupt(str(kind), k, clean_poses, clean_widths, others, own, rng)
                if made is not None:
                    poses[k], widths[k] = made
                    planted.append(PlantedGrasp(scene, obj, k, str(kind)))
                    break
        out[obj] = ga6d_io.Grasps(poses, widths)
    return out, planted


def plant_dataset(src: str | Path, out: str | Path, rate: float, seed: int,
                  progress: Callable[[int], None] | None = None) -> PlantReport:
    """Copy Grasp-Anything-6D folder ``src`` to ``out`` with errors planted in its grasp files, and ``out/label_noise.json``."""
    rate = check_rate(rate)
    src, out = Path(src), Path(out)
    if out.resolve() == src.resolve():
        raise InputError("--out must be another folder: the source dataset is never changed")
    if out.exists() and any(out.iterdir()):
        raise InputError(f"{out} already exists and is not empty; plant into a new folder (nothing of an earlier run may stay)")
    try:
        dataset = ga6d_io.Dataset(src)
    except LGrasp6DError as exc:
        raise InputError(f"{src}: {exc}") from None
    report = PlantReport(problems=[{"file": p.file, "reason": p.reason} for p in dataset.open_problems + dataset.name_problems()])
    for sid in dataset.scene_ids():
        files = dataset.files(sid)
        for kind, names in (("pc", [files.pc]), ("pc_mask", list(files.masks.values())), ("grasp_prompt", [files.prompts])):
            for name in names:
                if name is not None:
                    _copy(dataset, kind, name, out, report)
        points, masks, grasps = None, {}, {}
        try:
            points = dataset.load_points(sid)
        except LGrasp6DError as exc:
            report.problems.append({"file": dataset.label("pc", files.pc), "reason": str(exc)})
        for obj, name in sorted(files.masks.items()):
            try:
                mask = dataset.load_mask(sid, obj, None if points is None else len(points))
                if mask is not None:
                    masks[obj] = mask
            except LGrasp6DError as exc:
                report.problems.append({"file": dataset.label("pc_mask", name), "reason": str(exc)})
        for obj, name in sorted(files.grasps.items()):
            try:
                grasps[obj] = dataset.load_grasps(sid, obj)
            except LGrasp6DError as exc:
                report.problems.append({"file": dataset.label("grasp", name), "reason": f"{exc} (copied unchanged, nothing planted)"})
                _copy(dataset, "grasp", name, out, report)
        planted, found = plant_scene(sid, grasps, points, masks, rate, seed)
        for obj, g in planted.items():
            ga6d_io.write_grasps(out, sid, obj, g.poses, g.widths)
            report.grasps += len(g.widths)
        report.planted.extend(found)
        report.scenes += 1
        if progress:
            progress(1)
    write_truth(out, rate, seed, report.planted)
    return report


def _copy(dataset: ga6d_io.Dataset, kind: str, name: str, out: Path, report: PlantReport) -> None:
    """A file copied byte for byte, or a problem when it cannot be read (the run goes on)."""
    try:
        data = dataset.read_bytes(kind, name)
    except LGrasp6DError as exc:
        report.problems.append({"file": dataset.label(kind, name), "reason": f"{exc} (not copied)"})
        return
    write_atomic(out / kind / name, lambda fh: fh.write(data))


def write_truth(root: str | Path, rate: float, seed: int, planted: list[PlantedGrasp]) -> Path:
    """``ROOT/label_noise.json``, sorted, so the same run writes the same bytes."""
    doc = {"format": FORMAT, "rate": float(rate), "seed": int(seed), "kinds": list(KINDS),
           "errors": [asdict(p) for p in sorted(planted, key=lambda p: (p.scene, p.object, p.grasp))]}
    data = (json.dumps(doc, indent=1, sort_keys=True) + "\n").encode()
    path = Path(root) / TRUTH_FILE
    write_atomic(path, lambda fh: fh.write(data))
    return path


def read_truth(root: str | Path) -> list[PlantedGrasp]:
    """The planted errors recorded under ``root`` (InputError when the file is missing or not ours)."""
    return read_entries(Path(root) / TRUTH_FILE, FORMAT, "errors",
                        lambda e: PlantedGrasp(str(e["scene"]), int(e["object"]), int(e["grasp"]), str(e["kind"])),
                        "planted-error record", "make one with `lgrasp6d plant-noise`")
