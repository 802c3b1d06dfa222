"""Object labels on any point cloud: select points (:func:`select_in_rect`: a browser camera's screen rectangle;
:func:`select_in_image_box`: the dataset camera's image), refine a rough box to one object (:func:`grow_selection`),
and keep a :class:`LabelSet` with undo; :mod:`annotate.labels.label_files` saves and loads it.
"""

from __future__ import annotations

from collections import deque
from typing import Any, Iterable, Literal, Sequence

import numpy as np
from scipy.spatial import cKDTree

from annotate.lift.lift_convention import FOV_DEG
from model.errors import InputError
from model.geometry.plane import Plane, support_plane
from model.geometry.segments import COLOUR_TOL, colour_features, largest_part

GROW_RADIUS = 0.025  # m: the demo clouds (8192 points a tabletop) keep every object connected at this link length
RAY_RADIUS = 0.006  # m: a click picks a point this close to its ray (the cloud's 4 mm points are drawn about this wide)
Refine = Literal["grow", "clean", "none"]
REFINES: tuple[str, ...] = ("grow", "clean", "none")
PALETTE = np.array([[230, 25, 75], [60, 180, 75], [0, 130, 200], [245, 130, 48], [145, 30, 180], [70, 240, 240],
                    [240, 50, 230], [210, 245, 60], [250, 190, 212], [0, 128, 128], [170, 110, 40], [128, 0, 0]], np.uint8)


class LabelError(InputError):
    """A label edit or save that cannot be made (empty selection, unknown object, a zipped target folder)."""


def _xyz(points: np.ndarray) -> np.ndarray:
    arr = np.asarray(points, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] < 3:
        raise InputError(f"points must be (N, 3) or (N, 6), got shape {arr.shape}")
    return arr[:, :3]


# ------------------------------------------------------------------------------ selection
def project(points_xyz: np.ndarray, T_world_camera: np.ndarray, fov: float, aspect: float) -> tuple[np.ndarray, np.ndarray]:
    """Screen coordinates ``(N, 2)`` in 0..1 (OpenCV: x right, y down) of world points, and which are in front;
    ``T_world_camera`` the camera's 4x4 pose (viser's ``wxyz``, ``position``), ``fov`` vertical (radians), ``aspect`` w/h."""
    T = np.asarray(T_world_camera, dtype=np.float64)
    cam = (_xyz(points_xyz) - T[:3, 3]) @ T[:3, :3]  # R^T (p - t), row by row
    z, t = cam[:, 2], np.tan(fov / 2.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = np.stack([0.5 + 0.5 * cam[:, 0] / (z * t * aspect), 0.5 + 0.5 * cam[:, 1] / (z * t)], 1)
    return uv, z > 1e-9


def select_in_rect(points_xyz: np.ndarray, T_world_camera: np.ndarray, fov: float, aspect: float,
                   screen_min: Sequence[float], screen_max: Sequence[float]) -> np.ndarray:
    """Bool mask of the world points in front of the camera that project into the rectangle (hidden ones too)."""
    uv, front = project(points_xyz, T_world_camera, fov, aspect)
    lo, hi = np.minimum(screen_min, screen_max), np.maximum(screen_min, screen_max)
    return front & np.all((uv >= lo) & (uv <= hi), axis=1)


def point_on_ray(points_xyz: np.ndarray, origin: Sequence[float], direction: Sequence[float],
                 radius: float = RAY_RADIUS) -> int | None:
    """The point a click's ray (world ``origin``, ``direction``) hits first: of the points within ``radius`` m of the
    ray and in front of it, the nearest along it; None when the ray passes them all."""
    xyz = _xyz(points_xyz)
    d = np.asarray(direction, dtype=np.float64)
    d = d / max(float(np.linalg.norm(d)), 1e-12)
    rel = xyz - np.asarray(origin, dtype=np.float64)
    along = rel @ d
    off = np.linalg.norm(rel - along[:, None] * d, axis=1)
    near = np.flatnonzero((along > 0) & (off <= radius))
    if not len(near):
        return None
    return int(near[np.argmin(along[near])])


def select_in_image_box(points_xyz: np.ndarray, box: Sequence[float], fov_deg: float = FOV_DEG) -> np.ndarray:
    """Points in the dataset camera's frame inside ``box = (u0, v0, u1, v1)`` (0..1) of its square image."""
    return select_in_rect(points_xyz, np.eye(4), np.radians(fov_deg), 1.0, box[:2], box[2:])


# ----------------------------------------------------------------------------- refinement
def _usable(points: np.ndarray, mask: np.ndarray, plane: Plane | str | None) -> np.ndarray:
    """The finite points of ``mask`` off the support plane (``"auto"``: fitted here; None: no plane)."""
    plane = support_plane(points) if isinstance(plane, str) else plane
    ok = np.asarray(mask, dtype=bool) & np.isfinite(points[:, :3]).all(1)
    return ok & (_xyz(points) @ plane.normal + plane.offset > plane.tol) if plane is not None else ok


def clean_selection(points: np.ndarray, mask: np.ndarray, *, radius: float = GROW_RADIUS,
                    plane: Plane | Literal["auto"] | None = "auto") -> np.ndarray:
    """Shrink a rough selection to one object: drop its points on the support plane, keep its largest connected part."""
    points = np.asarray(points, dtype=np.float64)
    out = np.zeros(len(points), dtype=bool)
    out[largest_part(points[:, :3], np.flatnonzero(_usable(points, mask, plane)), radius)] = True
    return out


def grow_selection(points: np.ndarray, seed_mask: np.ndarray, *, radius: float = GROW_RADIUS, colour_tol: float = COLOUR_TOL,
                   max_points: int | None = None, plane: Plane | Literal["auto"] | None = "auto") -> np.ndarray:
    """A rough seed (a box's points) -> one object's mask, over ``points`` ``(N, 6)`` (camera frame, rgb 0..1).

    Criteria: (1) geometry: points on the support plane (the table, :func:`support_plane`) are never
    taken; (2) the core: of the seed's other points, the largest part connected by links shorter
    than ``radius`` between points of close colour (distance under ``colour_tol``) - the box's main
    object without the table behind it or the edges of others; (3) growth: breadth-first from the
    core over links shorter than ``radius``, taking points within ``colour_tol`` of the core's median
    colour (the core's, not the neighbour's: no drift across a soft boundary). Colour:
    :func:`model.geometry.segments.colour_features`. ``max_points`` caps the mask (the last layer is cut).
    """
    points = np.asarray(points, dtype=np.float64)
    xyz, feats = points[:, :3], colour_features(points[:, 3:6])
    allowed = _usable(points, np.ones(len(points), dtype=bool), plane)
    mask = np.zeros(len(points), dtype=bool)
    frontier = largest_part(xyz, np.flatnonzero(allowed & np.asarray(seed_mask, dtype=bool)), radius, feats, colour_tol)
    if len(frontier) == 0:
        return mask
    allowed &= np.linalg.norm(feats - np.median(feats[frontier], 0), axis=1) < colour_tol
    limit = len(points) if max_points is None else int(max_points)
    allowed_idx = np.flatnonzero(allowed)
    tree = cKDTree(xyz[allowed_idx])
    frontier = frontier[:limit]
    while len(frontier):
        mask[frontier] = True
        near = tree.query_ball_point(xyz[frontier], radius)
        cand = allowed_idx[np.unique(np.concatenate([np.asarray(n, dtype=np.intp) for n in near]))]
        frontier = cand[~mask[cand]][: limit - int(mask.sum())]
    return mask


def refine_selection(points: np.ndarray, mask: np.ndarray, how: Refine = "grow", **kwargs: Any) -> np.ndarray:
    """``"grow"`` (:func:`grow_selection`, keyword arguments passed on), ``"clean"`` (:func:`clean_selection`) or ``"none"``."""
    if how not in REFINES:
        raise InputError(f"refine must be one of {REFINES}, not {how!r}")
    if how == "clean":
        kwargs = {k: v for k, v in kwargs.items() if k in ("radius", "plane")}
    return grow_selection(points, mask, **kwargs) if how == "grow" else clean_selection(points, mask, **kwargs) if how == "clean" \
        else np.asarray(mask, dtype=bool).copy()


# ------------------------------------------------------------------------------ the set
class LabelSet:
    """Objects over one cloud of ``n_points``: ``owner[p]`` is point p's object (-1: none), object i named ``prompts[i]``.

    A point belongs to at most one object: :meth:`add` and :meth:`extend` take points from the
    objects that had them (the later edit wins). Every edit can be undone (the last ``history``) and
    is logged in :attr:`log` (op, object, points, and the caller's ``note``; the manifest keeps it).
    """

    def __init__(self, n_points: int, *, history: int = 200) -> None:
        self._owner = np.full(int(n_points), -1, dtype=np.int32)
        self._prompts: list[str] = []
        self._history: deque = deque(maxlen=history)
        self.log: list[dict] = []

    @classmethod
    def from_masks(cls, masks: Sequence[np.ndarray], prompts: Sequence[str] | None = None, n_points: int | None = None) -> LabelSet:
        """Objects from masks, in order (a point in several stays with the last); missing prompts are ``""``."""
        prompts = list(prompts or [])
        out = cls(n_points if n_points is not None else (len(masks[0]) if len(masks) else 0))
        for i in range(max(len(masks), len(prompts))):
            if i < len(masks):
                out._owner[out._mask(masks[i])] = i
            out._prompts.append(str(prompts[i]) if i < len(prompts) else "")
        return out

    @property
    def n_points(self) -> int:
        return len(self._owner)

    @property
    def owner(self) -> np.ndarray:
        return self._owner.copy()

    @property
    def prompts(self) -> list[str]:
        return list(self._prompts)

    def __len__(self) -> int:
        return len(self._prompts)

    def masks(self) -> list[np.ndarray]:
        return [self._owner == i for i in range(len(self))]

    def _mask(self, mask: np.ndarray) -> np.ndarray:
        m = np.asarray(mask)
        if m.shape != self._owner.shape:
            raise LabelError(f"a selection over {m.shape} points on a cloud of {self.n_points}")
        return m.astype(bool)

    def _index(self, index: int) -> int:
        if not isinstance(index, (int, np.integer)) or not 0 <= index < len(self):
            raise LabelError(f"no object {index!r} (there are {len(self)})")
        return int(index)

    def _apply(self, owner: np.ndarray, prompts: list[str], op: str, index: int, points: int, note: dict | None) -> None:
        changed = np.flatnonzero(owner != self._owner)
        self._history.append((changed, self._owner[changed].copy(), list(self._prompts), len(self.log)))
        self._owner, self._prompts = owner, prompts
        self.log.append({"op": op, "object": index, "points": points, **(note or {})})

    def add(self, mask: np.ndarray, prompt: str = "", *, note: dict | None = None) -> int:
        """A new object of the selected points (taken from any object that had them); its index."""
        m = self._mask(mask)
        if not m.any():
            raise LabelError("the selection holds no points")
        owner = self._owner.copy()
        owner[m] = len(self)
        self._apply(owner, [*self._prompts, str(prompt)], "add", len(self), int(m.sum()), note)
        return len(self) - 1

    def extend(self, index: int, mask: np.ndarray, *, note: dict | None = None) -> int:
        """Give the selected points to object ``index``; how many it gained."""
        i = self._index(index)
        return self._set(self._mask(mask), i, "extend", i, note)

    def remove_points(self, index: int, mask: np.ndarray, *, note: dict | None = None) -> int:
        """Take the selected points out of object ``index`` (they become unlabelled); how many."""
        i = self._index(index)
        return self._set(self._mask(mask) & (self._owner == i), -1, "remove", i, note)

    def _set(self, m: np.ndarray, value: int, op: str, index: int, note: dict | None) -> int:
        owner = self._owner.copy()
        owner[m] = value
        changed = int((owner != self._owner).sum())
        self._apply(owner, list(self._prompts), op, index, changed, note)
        return changed

    def rename(self, index: int, prompt: str) -> None:
        i = self._index(index)
        prompts = [str(prompt) if k == i else p for k, p in enumerate(self._prompts)]
        self._apply(self._owner.copy(), prompts, "rename", i, 0, {"prompt": str(prompt)})

    def delete(self, index: int) -> None:
        """Remove object ``index``; later objects move down one index."""
        i = self._index(index)
        owner = self._owner.copy()
        gone = owner == i
        owner[gone] = -1
        owner[owner > i] -= 1
        self._apply(owner, self._prompts[:i] + self._prompts[i + 1:], "delete", i, int(gone.sum()), None)

    def undo(self) -> bool:
        """Take back the last edit; False when there is none."""
        if not self._history:
            return False
        changed, before, prompts, log_len = self._history.pop()
        self._owner = self._owner.copy()
        self._owner[changed] = before
        self._prompts, self.log = prompts, self.log[:log_len]
        return True

    def colours(self, base: np.ndarray | None = None) -> np.ndarray:
        """``(N, 3)`` uint8: each object's palette colour; unlabelled points ``base`` (rgb in 0..1) or grey."""
        out = np.full((self.n_points, 3), 150, dtype=np.uint8) if base is None else (np.asarray(base) * 255).clip(0, 255).astype(np.uint8)
        labelled = self._owner >= 0
        out[labelled] = PALETTE[self._owner[labelled] % len(PALETTE)]
        return out

    def take(self, rows: np.ndarray) -> LabelSet:
        """The labels of points ``rows`` (e.g. the shown subset of a file's cloud) as a new set: same objects, no history."""
        out = LabelSet(len(rows))
        out._owner, out._prompts, out.log = self._owner[np.asarray(rows)].copy(), list(self._prompts), list(self.log)
        return out


def spread_labels(shown: LabelSet, rows: np.ndarray, file_points: np.ndarray, *, max_distance: float = 0.02) -> LabelSet:
    """Labels of shown points (``rows[j]``: shown point j's row in the file) -> labels over all the file's rows.

    Shown rows keep their labels; every other finite row takes its nearest shown point's label when
    that point is within ``max_distance`` (so a cropped, resampled cloud labels its whole file).
    """
    rows, xyz = np.asarray(rows, dtype=np.intp), _xyz(file_points)
    out = shown.take(np.zeros(0, dtype=np.intp))
    out._owner = np.full(len(xyz), -1, dtype=np.int32)
    finite = np.flatnonzero(np.isfinite(xyz).all(1))
    if len(rows):
        dist, near = cKDTree(xyz[rows]).query(xyz[finite], distance_upper_bound=max_distance)
        hit = np.isfinite(dist)
        out._owner[finite[hit]] = shown.owner[near[hit]]
    out._owner[rows] = shown.owner
    return out


def label_by_boxes(points: np.ndarray, boxes: Iterable[tuple[Sequence[float], str]], *, refine: Refine = "grow",
                   fov_deg: float = FOV_DEG, **grow: Any) -> LabelSet:
    """Label a cloud from a script: each ``(box, prompt)`` (``box = (u0, v0, u1, v1)`` in 0..1 of the dataset camera's
    image) becomes an object, refined by ``refine`` (keywords go to :func:`grow_selection`); later boxes win."""
    points = np.asarray(points, dtype=np.float64)
    grow.setdefault("plane", support_plane(points) if refine != "none" else None)
    out = LabelSet(len(points))
    for box, prompt in boxes:
        mask = refine_selection(points, select_in_image_box(points, box, fov_deg), refine, **grow)
        out.add(mask, prompt, note={"tool": "image box", "box": [float(b) for b in box], "refine": refine})
    return out
