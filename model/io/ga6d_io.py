"""Grasp-Anything-6D on disk: lazy reading (folders or zips), validation, atomic writing.

A dataset root holds up to four kinds of file, each either in a folder or in ``<kind>.zip``
(members under ``<kind>/``):

- ``pc/{scene}.npy``          float64 (N, 6): xyz (camera frame, metres) + rgb in [0, 1]
- ``pc_mask/{scene}_{i}.npy`` uint8 (N,): 1 where the point belongs to object i
- ``grasp/{scene}_{i}``       pickle of (Rts (M, 4, 4) float64, ws (M,) float64)
- ``grasp_prompt/{scene}.pkl`` pickle of list[str], prompt i names object i

A scene is any id that appears in any kind; partial scenes are scenes. A labels-only folder
(masks and prompts of clouds kept elsewhere, like ``data/real-dev``) names the dataset its clouds
come from in ``labels.json`` (``"clouds"``, relative to the folder) or takes it as ``clouds=``. Opening a dataset reads
file names only; each file is read, size-capped and validated when asked for.
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any, Iterator, NamedTuple

import numpy as np

from model.io import safe_pickle
from model.io.dataset_files import FolderSource, Problem, ZipSource
from model.io.atomic import write_atomic
from model.errors import DatasetError, LGrasp6DError
from model.geometry.grasp import MAX_WIDTH
from model.io.npy import dumps_npy, loads_npy

KINDS = ("pc", "pc_mask", "grasp", "grasp_prompt")
ORTHO_TOL = 1e-4

_NAME = {
    "pc": re.compile(r"^(?P<scene>.+)\.npy$"),
    "pc_mask": re.compile(r"^(?P<scene>.+)_(?P<obj>\d+)\.npy$"),
    "grasp": re.compile(r"^(?P<scene>.+)_(?P<obj>\d+)$"),
    "grasp_prompt": re.compile(r"^(?P<scene>.+)\.pkl$"),
}


class Grasps(NamedTuple):
    """Grasps of one object: poses ``(M, 4, 4)`` in the camera frame and opening widths ``(M,)`` in metres."""

    poses: np.ndarray
    widths: np.ndarray


@dataclass
class Scene:
    """One scene, possibly partial: any field may be missing."""

    id: str
    points: np.ndarray | None = None
    masks: dict[int, np.ndarray] = field(default_factory=dict)
    grasps: dict[int, Grasps] = field(default_factory=dict)
    prompts: list[str] | None = None

    def objects(self) -> list[int]:
        """Object indices named by any of masks, grasps or prompts."""
        ids = set(self.masks) | set(self.grasps) | set(range(len(self.prompts or [])))
        return sorted(ids)

    @property
    def complete(self) -> bool:
        """Point cloud, prompts, and a mask and grasps for every prompted object."""
        if self.points is None or not self.prompts:
            return False
        return all(i in self.masks and i in self.grasps for i in range(len(self.prompts)))


@dataclass
class SceneFiles:
    """Names (within their kind) of the files that make up one scene."""

    pc: str | None = None
    masks: dict[int, str] = field(default_factory=dict)
    grasps: dict[int, str] = field(default_factory=dict)
    prompts: str | None = None


# ----------------------------------------------------------------------------- validation


def _as_float_array(arr: np.ndarray, label: str, what: str) -> np.ndarray:
    if arr.dtype.kind != "f":
        raise DatasetError(label, f"{what} has dtype {arr.dtype}, expected float64")
    if not np.isfinite(arr).all():
        raise DatasetError(label, f"{what} contains NaN or inf")
    return arr.astype(np.float64, copy=False)


def validate_points(arr: np.ndarray, label: str) -> np.ndarray:
    """A point cloud ``(N, 6)``: finite floats."""
    if arr.ndim != 2 or arr.shape[1] != 6 or arr.shape[0] == 0:
        raise DatasetError(label, f"point cloud has shape {arr.shape}, expected (N, 6) with N > 0")
    return _as_float_array(arr, label, "point cloud")


def validate_mask(arr: np.ndarray, label: str, n_points: int | None = None) -> np.ndarray:
    """An object mask ``(N,)`` of 0/1 -> bool; its length must match the point cloud."""
    if arr.ndim != 1:
        raise DatasetError(label, f"mask has shape {arr.shape}, expected (N,)")
    if arr.dtype.kind not in "biu":
        raise DatasetError(label, f"mask has dtype {arr.dtype}, expected uint8")
    if arr.size and not np.isin(arr, (0, 1)).all():
        raise DatasetError(label, "mask holds values other than 0 and 1")
    if n_points is not None and arr.shape[0] != n_points:
        raise DatasetError(label, f"mask has {arr.shape[0]} entries but the point cloud has {n_points} points")
    return arr.astype(bool)


def validate_grasps(obj: object, label: str) -> Grasps:
    """A pickled ``(Rts, ws)``: rigid poses and widths in (0, 0.2021] m."""
    if not isinstance(obj, (tuple, list)) or len(obj) != 2:
        raise DatasetError(label, "grasp file must hold a pair (poses, widths)")
    poses, widths = obj
    if not isinstance(poses, np.ndarray) or not isinstance(widths, np.ndarray):
        raise DatasetError(label, "grasp poses and widths must be numpy arrays")
    if poses.ndim != 3 or poses.shape[1:] != (4, 4):
        raise DatasetError(label, f"grasp poses have shape {poses.shape}, expected (M, 4, 4)")
    if widths.shape != (poses.shape[0],):
        raise DatasetError(label, f"{poses.shape[0]} grasp poses but widths of shape {widths.shape}")
    poses = _as_float_array(poses, label, "grasp poses")
    widths = _as_float_array(widths, label, "grasp widths")
    if poses.shape[0]:
        if not np.allclose(poses[:, 3], [0, 0, 0, 1], atol=ORTHO_TOL):
            bad = int(np.nonzero(~np.isclose(poses[:, 3], [0, 0, 0, 1], atol=ORTHO_TOL).all(1))[0][0])
            raise DatasetError(label, f"grasp {bad}: last row is not [0, 0, 0, 1]")
        rot = poses[:, :3, :3]
        # a rotation's entries lie in [-1, 1]: larger ones are refused before the products (which could overflow)
        too_big = np.abs(rot).max(axis=(1, 2)) > 1 + ORTHO_TOL
        rot = np.where(too_big[:, None, None], np.eye(3), rot)
        ortho_err = np.abs(rot @ np.swapaxes(rot, 1, 2) - np.eye(3)).max(axis=(1, 2))
        with np.errstate(divide="ignore", invalid="ignore"):  # a singular block's LU divides by zero: not rigid
            det = np.linalg.det(rot)
        ortho_err[too_big], det[too_big] = np.inf, np.nan
        bad = np.nonzero(too_big | (ortho_err > ORTHO_TOL) | ~(np.abs(det - 1) <= ORTHO_TOL))[0]
        if bad.size:
            i = int(bad[0])
            raise DatasetError(label, f"grasp {i}: rotation is not rigid (det {det[i]:.6f}, orthonormality error {ortho_err[i]:.2e})")
        bad = np.nonzero((widths <= 0) | (widths > MAX_WIDTH))[0]
        if bad.size:
            i = int(bad[0])
            raise DatasetError(label, f"grasp {i}: width {widths[i]:.4f} m outside (0, {MAX_WIDTH}]")
    return Grasps(poses, widths)


def validate_prompts(obj: object, label: str) -> list[str]:
    """A pickled list of prompt strings."""
    if not isinstance(obj, (list, tuple)) or not all(isinstance(p, str) for p in obj):
        raise DatasetError(label, "prompt file must hold a list of strings")
    return list(obj)


# ----------------------------------------------------------------------------- dataset
MANIFEST = "labels.json"  # a labelled folder's manifest (annotate.labels.labels writes it); its "clouds" names where the point clouds are


def _clouds_root(root: Path, clouds: str | os.PathLike | None, has_pc: bool) -> Path | None:
    """Where a dataset's clouds come from when not from ``root/pc``: ``clouds``, else the manifest's ``"clouds"``."""
    if clouds is None:
        manifest = root / MANIFEST
        try:
            clouds = None if has_pc or not manifest.is_file() else json.loads(manifest.read_text()).get("clouds")
        except (OSError, ValueError, AttributeError) as exc:
            raise DatasetError(str(manifest), f"not a readable manifest ({exc})") from None
        if clouds is None:
            return None
        clouds = root / clouds
    path = Path(clouds)
    if not path.is_dir():
        raise DatasetError(str(path), "the point clouds this labelled set refers to are not there "
                           "(real samples live in ../shared; pass --clouds DIR, a folder with pc/)")
    return path


class Dataset:
    """A Grasp-Anything-6D dataset root; lazy: opening it lists file names only."""

    def __init__(self, root: str | os.PathLike, clouds: str | os.PathLike | None = None) -> None:
        """Open ``root``; ``clouds`` (or, for a labels-only folder, its ``labels.json`` ``"clouds"``) is
        another dataset root whose ``pc/`` supplies the point clouds of the scenes ``root`` labels."""
        self.root = Path(root)
        if not self.root.is_dir():
            raise DatasetError(str(self.root), "not a folder")
        self._sources: dict[str, FolderSource | ZipSource] = {}
        self.open_problems: list[Problem] = []
        for kind in KINDS:
            self._open_kind(self.root, kind)
        self.clouds = _clouds_root(self.root, clouds, has_pc="pc" in self._sources)
        if self.clouds is not None:
            self._sources.pop("pc", None)
            self._open_kind(self.clouds, "pc")
        if not self._sources and not self.open_problems:
            raise DatasetError(str(self.root), "not a Grasp-Anything-6D dataset (no pc/, pc_mask/, grasp/ or grasp_prompt/, nor their .zip)")

    def _open_kind(self, root: Path, kind: str) -> None:
        folder, archive = root / kind, root / f"{kind}.zip"
        if folder.is_dir():
            self._sources[kind] = FolderSource(folder, root)
        elif archive.is_file():
            try:
                src = ZipSource(archive, kind)
            except DatasetError as exc:
                self.open_problems.append(Problem(exc.file, exc.reason))
                return
            self._sources[kind] = src
            self.open_problems.extend(src.bad_members)

    @property
    def kinds(self) -> list[str]:
        """The kinds of file this dataset has (folder or zip)."""
        return list(self._sources)

    def layout(self) -> dict[str, str]:
        """For each kind present, ``"folder"`` or ``"zip"``."""
        return {k: "zip" if isinstance(s, ZipSource) else "folder" for k, s in self._sources.items()}

    @cached_property
    def _index(self) -> tuple[dict[str, SceneFiles], list[Problem]]:
        scenes: dict[str, SceneFiles] = {}
        problems: list[Problem] = []
        for kind, src in sorted(self._sources.items(), key=lambda ks: ks[0] == "pc"):  # labels first, then their clouds
            pattern = _NAME[kind]
            for name in src.names():
                m = pattern.match(name)
                if not m:
                    problems.append(Problem(src.label(name), f"unexpected file name in {kind}/"))
                    continue
                if kind == "pc" and self.clouds is not None and m["scene"] not in scenes:
                    continue  # a cloud another root labels only counts when this root labels it
                files = scenes.setdefault(m["scene"], SceneFiles())
                if kind == "pc":
                    files.pc = name
                elif kind == "grasp_prompt":
                    files.prompts = name
                elif kind == "pc_mask":
                    files.masks[int(m["obj"])] = name
                else:
                    files.grasps[int(m["obj"])] = name
        return dict(sorted(scenes.items())), problems

    def refresh(self) -> None:
        """Forget the cached file listing, so files written since (a Label-mode save) are seen."""
        vars(self).pop("_index", None)

    def scene_ids(self) -> list[str]:
        """All scene ids, sorted by name (the order the 80/20 split uses)."""
        return list(self._index[0])

    def name_problems(self) -> list[Problem]:
        """Files whose names do not fit the layout, and zip members refused on opening."""
        return self.open_problems + self._index[1]

    def files(self, scene_id: str) -> SceneFiles:
        """The files that make up ``scene_id``; raises LGrasp6DError for an unknown id."""
        try:
            return self._index[0][scene_id]
        except KeyError:
            raise LGrasp6DError(f"unknown scene {scene_id!r} in {self.root}") from None

    def __len__(self) -> int:
        return len(self._index[0])

    def __contains__(self, scene_id: object) -> bool:
        return scene_id in self._index[0]

    def label(self, kind: str, name: str) -> str:
        """The path (or zip:member) of a file, for messages."""
        return self._sources[kind].label(name)

    def read_bytes(self, kind: str, name: str) -> bytes:
        """A file's bytes as stored (folder or zip member), unvalidated (the loaders below validate)."""
        return self._sources[kind].read(name)

    def stamp(self, kind: str, name: str) -> str:
        """A file's size and modification time (folder) or size and CRC (zip): what a resumed import compares."""
        return self._sources[kind].stamp(name)

    # -- typed loaders: each validates and raises DatasetError naming the file

    def load_points(self, scene_id: str) -> np.ndarray | None:
        """The scene's point cloud ``(N, 6)`` float64, or None when it has none."""
        name = self.files(scene_id).pc
        if name is None:
            return None
        label = self.label("pc", name)
        return validate_points(loads_npy(self.read_bytes("pc", name), label), label)

    def load_mask(self, scene_id: str, obj: int, n_points: int | None = None) -> np.ndarray | None:
        """Object ``obj``'s mask as bool ``(N,)``, or None."""
        name = self.files(scene_id).masks.get(obj)
        if name is None:
            return None
        label = self.label("pc_mask", name)
        return validate_mask(loads_npy(self.read_bytes("pc_mask", name), label), label, n_points)

    def load_grasps(self, scene_id: str, obj: int) -> Grasps | None:
        """Object ``obj``'s grasps, or None."""
        name = self.files(scene_id).grasps.get(obj)
        if name is None:
            return None
        label = self.label("grasp", name)
        return validate_grasps(safe_pickle.loads(self.read_bytes("grasp", name), label), label)

    def load_prompts(self, scene_id: str) -> list[str] | None:
        """The scene's prompts (prompt i names object i), or None."""
        name = self.files(scene_id).prompts
        if name is None:
            return None
        label = self.label("grasp_prompt", name)
        return validate_prompts(safe_pickle.loads(self.read_bytes("grasp_prompt", name), label), label)

    def load_scene(self, scene_id: str) -> Scene:
        """Everything stored for a scene; the first bad file raises DatasetError."""
        files = self.files(scene_id)
        points = self.load_points(scene_id)
        n = None if points is None else points.shape[0]
        return Scene(
            id=scene_id,
            points=points,
            masks={i: self.load_mask(scene_id, i, n) for i in sorted(files.masks)},
            grasps={i: self.load_grasps(scene_id, i) for i in sorted(files.grasps)},
            prompts=self.load_prompts(scene_id),
        )

    def check_scene(self, scene_id: str) -> tuple[Scene, list[Problem]]:
        """Load what can be loaded of a scene, collecting a Problem for each bad file instead of raising."""
        return check_scene(self, scene_id)

    def iter_checked(self) -> Iterator[tuple[Scene, list[Problem]]]:
        """Every scene, loaded with its problems collected; one bad file never stops the rest."""
        for scene_id in self.scene_ids():
            yield self.check_scene(scene_id)


def check_scene(reader: Any, scene_id: str) -> tuple[Scene, list[Problem]]:
    """What ``reader`` (a :class:`Dataset`, or any reader with its ``files`` and ``load_*`` methods) can load of a
    scene, with a Problem for each part that cannot be read: one bad file never hides the rest."""
    files = reader.files(scene_id)
    scene = Scene(id=scene_id)
    problems: list[Problem] = []

    def attempt(fn, *args):
        try:
            return fn(*args)
        except DatasetError as exc:
            problems.append(Problem(exc.file, exc.reason))
            return None

    scene.points = attempt(reader.load_points, scene_id)
    n = None if scene.points is None else scene.points.shape[0]
    masks = {i: attempt(reader.load_mask, scene_id, i, n) for i in sorted(files.masks)}
    scene.masks = {i: m for i, m in masks.items() if m is not None}
    grasps = {i: attempt(reader.load_grasps, scene_id, i) for i in sorted(files.grasps)}
    scene.grasps = {i: g for i, g in grasps.items() if g is not None}
    scene.prompts = attempt(reader.load_prompts, scene_id)
    return scene, problems


# ----------------------------------------------------------------------------- writing


def _atomic_write(path: Path, data: bytes) -> None:
    write_atomic(path, lambda fh: fh.write(data))


def check_scene_id(scene_id: str) -> None:
    """Ids must be plain file names, and must not end in ``_<digits>`` (``{scene}_{i}`` would misparse)."""
    if not scene_id or "/" in scene_id or "\\" in scene_id or scene_id.startswith(".") or re.search(r"_\d+$", scene_id):
        raise LGrasp6DError(f"invalid scene id {scene_id!r} (a plain name, not ending in _<digits>)")


_SUFFIX = {"pc": ".npy", "pc_mask": ".npy", "grasp": "", "grasp_prompt": ".pkl"}


def part_path(kind: str, scene_id: str, obj: int | None = None) -> str:
    """A scene part's path under the dataset root, e.g. ``pc_mask/{scene}_{i}.npy``: the folder layout's one home."""
    check_scene_id(scene_id)
    return f"{kind}/{scene_id if obj is None else f'{scene_id}_{int(obj)}'}{_SUFFIX[kind]}"


def part_object(kind: str, scene_id: str, file_name: str) -> int | None:
    """The object index in a ``kind`` file's name when it is one of ``scene_id``'s (``{scene}_{i}``), else None."""
    m = _NAME[kind].match(file_name)
    return int(m["obj"]) if m and "obj" in m.groupdict() and m["scene"] == scene_id else None


def mask_bytes(mask: np.ndarray, label: str) -> bytes:
    """A mask as its file holds it (uint8 (N,) ``.npy``), checked first."""
    arr = np.asarray(mask)
    validate_mask(arr, label)
    return dumps_npy(arr.astype(np.uint8))


def prompts_bytes(prompts: list[str], label: str) -> bytes:
    """Prompts as their file holds them (a pickle of list[str]), checked first."""
    return safe_pickle.dumps(validate_prompts(list(prompts), label))


def write_points(root: str | os.PathLike, scene_id: str, points: np.ndarray) -> Path:
    """Write ``pc/{scene}.npy`` (float64 (N, 6))."""
    path = Path(root) / part_path("pc", scene_id)
    arr = validate_points(np.ascontiguousarray(points, dtype=np.float64), str(path))
    _atomic_write(path, dumps_npy(arr))
    return path


def write_mask(root: str | os.PathLike, scene_id: str, obj: int, mask: np.ndarray) -> Path:
    """Write ``pc_mask/{scene}_{i}.npy`` (uint8 (N,))."""
    path = Path(root) / part_path("pc_mask", scene_id, obj)
    _atomic_write(path, mask_bytes(mask, str(path)))
    return path


def write_grasps(root: str | os.PathLike, scene_id: str, obj: int, poses: np.ndarray, widths: np.ndarray) -> Path:
    """Write ``grasp/{scene}_{i}`` (pickle of (Rts float64 (M, 4, 4), ws float64 (M,)))."""
    path = Path(root) / part_path("grasp", scene_id, obj)
    grasps = validate_grasps(
        (np.ascontiguousarray(poses, dtype=np.float64), np.ascontiguousarray(widths, dtype=np.float64)), str(path)
    )
    _atomic_write(path, safe_pickle.dumps((grasps.poses, grasps.widths)))
    return path


def write_prompts(root: str | os.PathLike, scene_id: str, prompts: list[str]) -> Path:
    """Write ``grasp_prompt/{scene}.pkl`` (pickle of list[str])."""
    path = Path(root) / part_path("grasp_prompt", scene_id)
    _atomic_write(path, prompts_bytes(prompts, str(path)))
    return path


def write_scene(root: str | os.PathLike, scene: Scene) -> list[Path]:
    """Write every part a scene has, in the folder layout."""
    written = []
    if scene.points is not None:
        written.append(write_points(root, scene.id, scene.points))
    for i, mask in sorted(scene.masks.items()):
        written.append(write_mask(root, scene.id, i, mask))
    for i, g in sorted(scene.grasps.items()):
        written.append(write_grasps(root, scene.id, i, g.poses, g.widths))
    if scene.prompts is not None:
        written.append(write_prompts(root, scene.id, scene.prompts))
    return written
