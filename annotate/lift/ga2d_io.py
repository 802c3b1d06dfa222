"""The 2D Grasp-Anything layout: writer (for synthetic scenes) and reader (for the lifting pipeline).

A root holds, per scene (image) and object ``i``:

- ``image/{scene}.jpg``                   416x416 RGB
- ``depth/{scene}.npy``                   float32 (H, W) camera z-depth in metres
- ``mask/{scene}_{i}.npy``                bool (H, W) object mask
- ``grasp_label_positive/{scene}_{i}.pt`` torch float32 (N, 6) rows ``[quality, x, y, w, h, theta_deg]``
                                          (``annotate.lift.lift_convention`` defines x, y, w, h, theta)
- ``prompt/{scene}.pkl``                  pickle of list[str]; Grasp-Anything's ``(description, list[str])`` is read too
- ``truth_6d/{scene}_{i}``                pickle of (poses (N, 4, 4), widths (N,)) as ``grasp/``: the 6-DoF
                                          grasps the rectangles were made from (synthetic scenes only)

Reading never unpickles code: ``.pt`` through ``torch.load(weights_only=True)``, pickles through
``model.io.safe_pickle``. The object index is split off at the last underscore.
"""

from __future__ import annotations

import io
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from PIL import Image

from model.io import safe_pickle
from model.errors import DatasetError, LGrasp6DError, first_line
from model.io.atomic import write_atomic
from model.io.ga6d_io import Grasps, check_scene_id, validate_grasps, validate_prompts
from model.io.npy import dumps_npy, loads_npy

FOLDERS = ("image", "depth", "mask", "grasp_label_positive", "prompt", "truth_6d")
JPEG_QUALITY = 95
_OBJ = re.compile(r"^(?P<scene>.+)_(?P<obj>\d+)(?P<ext>\.npy|\.pt|)$")


def _atomic_write(path: Path, data: bytes) -> Path:
    return write_atomic(path, lambda fh: fh.write(data))


# ----------------------------------------------------------------------------- writing


def write_image(root: str | os.PathLike, scene_id: str, rgb: np.ndarray) -> Path:
    """``image/{scene}.jpg`` from an (H, W, 3) uint8 array (deterministic bytes)."""
    check_scene_id(scene_id)
    buf = io.BytesIO()
    Image.fromarray(np.asarray(rgb, np.uint8), "RGB").save(buf, format="JPEG", quality=JPEG_QUALITY)
    return _atomic_write(Path(root) / "image" / f"{scene_id}.jpg", buf.getvalue())


def write_depth(root: str | os.PathLike, scene_id: str, depth: np.ndarray) -> Path:
    """``depth/{scene}.npy``: float32 (H, W) metres."""
    check_scene_id(scene_id)
    return _atomic_write(Path(root) / "depth" / f"{scene_id}.npy", dumps_npy(np.asarray(depth, np.float32)))


def write_mask(root: str | os.PathLike, scene_id: str, obj: int, mask: np.ndarray) -> Path:
    """``mask/{scene}_{i}.npy``: bool (H, W)."""
    check_scene_id(scene_id)
    return _atomic_write(Path(root) / "mask" / f"{scene_id}_{int(obj)}.npy", dumps_npy(np.asarray(mask, bool)))


def write_rects(root: str | os.PathLike, scene_id: str, obj: int, rows: np.ndarray) -> Path:
    """``grasp_label_positive/{scene}_{i}.pt``: float32 (N, 6) ``[quality, x, y, w, h, theta_deg]``."""
    check_scene_id(scene_id)
    rows = np.asarray(rows, np.float32).reshape(-1, 6)
    buf = io.BytesIO()
    torch.save(torch.from_numpy(rows.copy()), buf)
    return _atomic_write(Path(root) / "grasp_label_positive" / f"{scene_id}_{int(obj)}.pt", buf.getvalue())


def write_prompts(root: str | os.PathLike, scene_id: str, prompts: list[str]) -> Path:
    """``prompt/{scene}.pkl``: pickle of list[str]."""
    check_scene_id(scene_id)
    data = safe_pickle.dumps(validate_prompts(list(prompts), scene_id))
    return _atomic_write(Path(root) / "prompt" / f"{scene_id}.pkl", data)


def write_truth(root: str | os.PathLike, scene_id: str, obj: int, poses: np.ndarray, widths: np.ndarray) -> Path:
    """``truth_6d/{scene}_{i}``: the 6-DoF grasps behind the rectangles, in the ``grasp/`` pickle format."""
    check_scene_id(scene_id)
    path = Path(root) / "truth_6d" / f"{scene_id}_{int(obj)}"
    g = validate_grasps((np.ascontiguousarray(poses, np.float64), np.ascontiguousarray(widths, np.float64)), str(path))
    return _atomic_write(path, safe_pickle.dumps((g.poses, g.widths)))


# ----------------------------------------------------------------------------- reading


@dataclass
class GA2DScene:
    """One image with whatever the root holds for it."""

    id: str
    image: np.ndarray | None = None  # (H, W, 3) uint8
    depth: np.ndarray | None = None  # (H, W) float32
    masks: dict[int, np.ndarray] = field(default_factory=dict)
    rects: dict[int, np.ndarray] = field(default_factory=dict)  # (N, 6) float32
    prompts: list[str] | None = None
    truth: dict[int, Grasps] = field(default_factory=dict)


class GA2DDataset:
    """A Grasp-Anything 2D root; lists file names on opening, reads a scene when asked."""

    def __init__(self, root: str | os.PathLike) -> None:
        self.root = Path(root)
        if not self.root.is_dir():
            raise DatasetError(str(self.root), "not a folder")
        if not any((self.root / f).is_dir() for f in FOLDERS):
            raise DatasetError(str(self.root), f"not a Grasp-Anything 2D root (none of {', '.join(FOLDERS)})")
        self._objects: dict[str, dict[str, dict[int, str]]] = {}
        scenes: set[str] = set()
        for folder in FOLDERS:
            d = self.root / folder
            if not d.is_dir():
                continue
            for name in sorted(os.listdir(d)):
                if name.startswith("."):
                    continue
                if folder in ("image", "depth", "prompt"):
                    scenes.add(Path(name).stem)
                    continue
                m = _OBJ.match(name)
                if m:
                    scenes.add(m["scene"])
                    self._objects.setdefault(m["scene"], {}).setdefault(folder, {})[int(m["obj"])] = name
        self._scenes = sorted(scenes)

    def scene_ids(self) -> list[str]:
        """All scene ids, sorted."""
        return list(self._scenes)

    def __len__(self) -> int:
        return len(self._scenes)

    def _path(self, folder: str, name: str) -> Path:
        return self.root / folder / name

    def load_image(self, scene_id: str) -> np.ndarray | None:
        path = self._path("image", f"{scene_id}.jpg")
        if not path.is_file():
            return None
        try:
            with Image.open(path) as im:
                return np.asarray(im.convert("RGB"))
        except OSError as exc:
            raise DatasetError(str(path), f"not a readable image ({exc})") from None

    def load_depth(self, scene_id: str) -> np.ndarray | None:
        path = self._path("depth", f"{scene_id}.npy")
        if not path.is_file():
            return None
        arr = loads_npy(path.read_bytes(), str(path))
        if arr.ndim != 2 or arr.dtype.kind != "f":
            raise DatasetError(str(path), f"depth must be a float (H, W) array, got {arr.dtype} {arr.shape}")
        return arr

    def load_mask(self, scene_id: str, obj: int) -> np.ndarray | None:
        name = self._objects.get(scene_id, {}).get("mask", {}).get(obj)
        if name is None:
            return None
        path = self._path("mask", name)
        arr = loads_npy(path.read_bytes(), str(path))
        if arr.ndim != 2 or arr.dtype.kind not in "biu":
            raise DatasetError(str(path), f"mask must be a bool (H, W) array, got {arr.dtype} {arr.shape}")
        return arr.astype(bool)

    def load_rects(self, scene_id: str, obj: int) -> np.ndarray | None:
        name = self._objects.get(scene_id, {}).get("grasp_label_positive", {}).get(obj)
        if name is None:
            return None
        path = self._path("grasp_label_positive", name)
        try:
            t = torch.load(path, weights_only=True, map_location="cpu")
        except Exception as exc:  # torch raises many types for a bad or unsafe file
            raise DatasetError(str(path), f"not a plain tensor file ({type(exc).__name__}: {first_line(exc)})") from None
        if not isinstance(t, torch.Tensor) or t.ndim != 2 or t.shape[1] != 6:
            raise DatasetError(str(path), "grasp labels must be an (N, 6) tensor [quality, x, y, w, h, theta]")
        return t.to(torch.float32).numpy()

    def load_prompts(self, scene_id: str) -> list[str] | None:
        path = self._path("prompt", f"{scene_id}.pkl")
        if not path.is_file():
            return None
        obj = safe_pickle.loads(path.read_bytes(), str(path))
        if isinstance(obj, tuple) and len(obj) == 2 and isinstance(obj[1], (list, tuple)):
            obj = obj[1]  # Grasp-Anything's (scene description, object queries)
        return validate_prompts(obj, str(path))

    def load_truth(self, scene_id: str, obj: int) -> Grasps | None:
        name = self._objects.get(scene_id, {}).get("truth_6d", {}).get(obj)
        if name is None:
            return None
        path = self._path("truth_6d", name)
        return validate_grasps(safe_pickle.loads(path.read_bytes(), str(path)), str(path))

    def objects(self, scene_id: str) -> list[int]:
        """Object indices with a mask, labels or truth for this scene."""
        ids: set[int] = set()
        for files in self._objects.get(scene_id, {}).values():
            ids |= set(files)
        return sorted(ids)

    def load_scene(self, scene_id: str) -> GA2DScene:
        """Everything stored for one scene."""
        if scene_id not in self._scenes:
            raise LGrasp6DError(f"unknown scene {scene_id!r} in {self.root}")
        scene = GA2DScene(scene_id, self.load_image(scene_id), self.load_depth(scene_id), prompts=self.load_prompts(scene_id))
        for i in self.objects(scene_id):
            for attr, loader in (("masks", self.load_mask), ("rects", self.load_rects), ("truth", self.load_truth)):
                value = loader(scene_id, i)
                if value is not None:
                    getattr(scene, attr)[i] = value
        return scene
