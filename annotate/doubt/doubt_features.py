"""What the cloud alone says about a lifted grasp: the margins behind the filters, and more (pure functions).

The filters of :mod:`annotate.lift.grasp_filters` give a yes/no; a grasp that barely passes them is
still suspect. Per grasp, in its own frame (x the closing axis, z the approach):

* ``held``: points of the object's mask between the fingers (the ``misses_object`` filter's count);
* ``other_share`` / ``table_share``: the share of points between the fingers that belong to
  another object / to no object — a label copied from a neighbour or moved off the object holds
  the wrong thing;
* ``clearance``: metres from the fingers' surface to the nearest scene point (the ``collision``
  filter's margin);
* ``width_ratio``: the opening over the smallest one that clears the object's surface in the finger
  slab (the labels' rule: fingers 4 mm clear of the object, plus up to 2 cm) — a far too wide
  opening, or one turned across a narrow side; ``excess`` is the same in metres (opening minus that
  width). The surface is the dense one lifting keeps (every mask pixel), else the cloud's points;
* ``antipodal``: |cos| of the angle between the closing axis and the cloud normals at the two
  contacts (the object points nearest each finger); 1 is a grip square on both faces;
* ``duplicate``: the grasp distance (:func:`grasp_distance`) to the object's nearest other grasp;
  ``duplicate_2d`` the same between the source rectangles (:func:`rect_distance`), which a depth
  edge under a jittered copy cannot hide; ``copy`` the same as ``duplicate`` with the widths'
  difference added (1 mm a unit): a copied label keeps its width, a neighbouring one rarely does;
* ``facing``: minus the cosine between the approach axis and the camera's line of sight to the
  grasp (camera-frame clouds: the camera at the origin). A gripper reaching from the unseen side,
  through the object or the table, faces the camera (``facing`` near 1); the cloud cannot show the
  collision there, since nothing behind the surface was seen.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from model.geometry.gripper import CLOSING_HALF_Y, FINGER_TIP, RADIUS, SPAN, STEM_TOP, needed_widths, slab_candidates

FEATURES = ("held", "other_share", "table_share", "clearance", "width_ratio", "excess", "antipodal", "duplicate",
            "duplicate_2d", "facing", "copy")
COPY_WIDTH_SCALE = 0.001  # m of width difference that count as one unit of grasp distance for ``copy``
NEAR = 0.01  # m: points this far beyond a finger's surface count for its clearance
MAX_CLEARANCE = 0.02  # m: reported when no point is nearer
NORMAL_NEIGHBOURS = 12
CENTRE_SCALE = 0.01  # m of centre offset that count as one unit of grasp distance
ANGLE_SCALE = 10.0  # degrees of axis turn that count as one unit


def point_labels(n: int, masks: dict[int, np.ndarray]) -> np.ndarray:
    """``(n,)`` int: the object each point belongs to, -1 for none (the table, clutter)."""
    labels = np.full(n, -1, int)
    for i, m in sorted(masks.items()):
        labels[np.asarray(m, bool)] = i
    return labels


def cloud_normals(xyz: np.ndarray, k: int = NORMAL_NEIGHBOURS) -> np.ndarray:
    """``(P, 3)`` unit normals: the smallest principal axis of each point's ``k`` nearest neighbours."""
    xyz = np.asarray(xyz, float)
    if len(xyz) < 3:
        return np.zeros_like(xyz)
    _, idx = cKDTree(xyz).query(xyz, min(k, len(xyz)))
    nb = xyz[idx] - xyz[idx].mean(1, keepdims=True)
    _, vecs = np.linalg.eigh(np.einsum("pki,pkj->pij", nb, nb))
    return vecs[:, :, 0]


class LazyNormals:
    """The cloud's normals (as :func:`cloud_normals` computes them), each computed the first time it is indexed.

    The antipodal part needs normals at the grasps' contacts only, a few hundred of a cloud's
    thousands of points: computing them all was 40 % of a scene's doubt time.
    """

    def __init__(self, xyz: np.ndarray, k: int = NORMAL_NEIGHBOURS) -> None:
        self.xyz = np.asarray(xyz, float)
        self.k = min(k, len(self.xyz))
        self._tree: cKDTree | None = None
        self._done = np.zeros(len(self.xyz), bool)
        self._normals = np.zeros_like(self.xyz)

    def __getitem__(self, idx: np.ndarray) -> np.ndarray:
        idx = np.asarray(idx, np.intp)
        need = np.unique(idx[~self._done[idx]])
        if len(need) and len(self.xyz) >= 3:
            if self._tree is None:
                self._tree = cKDTree(self.xyz)
            _, nb_idx = self._tree.query(self.xyz[need], self.k)
            nb = self.xyz[nb_idx] - self.xyz[nb_idx].mean(1, keepdims=True)
            _, vecs = np.linalg.eigh(np.einsum("pki,pkj->pij", nb, nb))
            self._normals[need] = vecs[:, :, 0]
        self._done[need] = True
        return self._normals[idx]


def grasp_centres(poses: np.ndarray) -> np.ndarray:
    """``(M, 3)`` centres of the closing volumes."""
    return poses[:, :3, 3] + poses[:, :3, 2] * (0.5 * (STEM_TOP + FINGER_TIP))


def grasp_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``(len(a), len(b))`` distance between grasps: centre offset / 1 cm + axis turns / 10°, twin-aware.

    The closing axis counts up to its sign (a grasp and its 180° twin are the same grip).
    """
    ca, cb = grasp_centres(a), grasp_centres(b)
    d = np.linalg.norm(ca[:, None] - cb[None], axis=-1) / CENTRE_SCALE
    close = np.abs(np.clip(a[:, None, :3, 0] * b[None, :, :3, 0], -1, 1).sum(-1)).clip(0, 1)
    approach = np.clip((a[:, None, :3, 2] * b[None, :, :3, 2]).sum(-1), -1, 1)
    return d + (np.degrees(np.arccos(close)) + np.degrees(np.arccos(approach))) / ANGLE_SCALE


RECT_CENTRE_SCALE = 2.0  # px of centre offset that count as one unit of rectangle distance
RECT_ANGLE_SCALE = 5.0  # degrees
RECT_WIDTH_SCALE = 0.05  # relative width difference


def rect_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``(len(a), len(b))`` distance between rectangle rows ``[quality, x, y, w, h, theta]``: centre / 2 px +
    angle (mod 180°) / 5° + relative width / 5 %."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    centre = np.hypot(a[:, None, 1] - b[None, :, 1], a[:, None, 2] - b[None, :, 2]) / RECT_CENTRE_SCALE
    turn = np.abs((a[:, None, 5] - b[None, :, 5] + 90.0) % 180.0 - 90.0) / RECT_ANGLE_SCALE
    width = np.abs(np.log(np.maximum(a[:, None, 3], 1e-6) / np.maximum(b[None, :, 3], 1e-6))) / RECT_WIDTH_SCALE
    return centre + turn + width


def rect_duplicates(rects: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """``(len(idx),)`` rectangle distance from rows ``idx`` to the nearest other row of the same object (all rows count)."""
    rects = np.asarray(rects, float)
    if len(rects) < 2:
        return np.full(len(idx), 100.0)
    d = rect_distance(rects[idx], rects)
    d[np.arange(len(idx)), idx] = np.inf
    return d.min(1)


def grasp_features(xyz: np.ndarray, labels: np.ndarray, normals: np.ndarray | LazyNormals, obj: int,
                   poses: np.ndarray, widths: np.ndarray, surface: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Each of :data:`FEATURES` as an ``(M,)`` array for grasps ``poses``/``widths`` of object ``obj``.

    ``surface``: the object's dense visible surface ``(K, 3)`` for the width parts (None: its cloud points).
    """
    m = len(widths)
    out = {f: np.zeros(m) for f in FEATURES}
    if m == 0:
        return out
    poses, widths = np.asarray(poses, float), np.asarray(widths, float)
    half_y = max(CLOSING_HALF_Y, RADIUS + NEAR)
    m_idx, p_idx, q = slab_candidates(xyz, poses, half_y)
    half = SPAN * widths[m_idx]
    z_in = (q[:, 2] > STEM_TOP) & (q[:, 2] < FINGER_TIP)
    between = z_in & (np.abs(q[:, 0]) < half) & (np.abs(q[:, 1]) < CLOSING_HALF_Y)
    lab = labels[p_idx]
    own = lab == obj
    inside = np.bincount(m_idx[between], minlength=m)
    out["held"] = np.bincount(m_idx[between & own], minlength=m).astype(float)
    with np.errstate(invalid="ignore", divide="ignore"):
        out["other_share"] = np.where(inside > 0, np.bincount(m_idx[between & (lab >= 0) & ~own], minlength=m) / inside, 0.0)
        out["table_share"] = np.where(inside > 0, np.bincount(m_idx[between & (lab < 0)], minlength=m) / inside, 0.0)
    # clearance: distance from a finger's surface to the points beside it (the finger is a rod along z at x = ±half)
    finger_z = (q[:, 2] > STEM_TOP - RADIUS) & (q[:, 2] < FINGER_TIP + RADIUS)
    gap = np.hypot(np.abs(np.abs(q[:, 0]) - half), q[:, 1]) - RADIUS
    near = finger_z & (gap < MAX_CLEARANCE)
    clear = np.full(m, MAX_CLEARANCE)
    np.minimum.at(clear, m_idx[near], np.maximum(gap[near], 0.0))
    out["clearance"] = clear
    # width ratio: the opening over the one the labels' rule asks for from the object's surface in the finger slab
    needed = needed_widths(xyz[labels == obj] if surface is None else surface, poses)
    has = np.isfinite(needed)
    out["width_ratio"] = np.where(has, widths / np.maximum(np.nan_to_num(needed, nan=1.0), 1e-3), 3.0)
    out["excess"] = np.where(has, widths - np.nan_to_num(needed), widths)
    # antipodality: normals at the object point nearest each finger, against the closing axis
    anti = np.zeros(m)
    for side in (-1.0, 1.0):
        sel = np.nonzero(between & own & (side * q[:, 0] > 0))[0]
        best = np.full(m, -1)
        order = sel[np.lexsort((np.abs(q[sel, 0]), m_idx[sel]))]  # by grasp, then |x|: the last per grasp is outermost
        grasp = m_idx[order]
        last = np.r_[grasp[1:] != grasp[:-1], True] if len(order) else np.zeros(0, bool)
        best[grasp[last]] = p_idx[order][last]
        ok = best >= 0
        cos = np.zeros(m)
        cos[ok] = np.abs(np.einsum("mi,mi->m", normals[best[ok]], poses[ok, :3, 0]))
        anti += 0.5 * cos
    out["antipodal"] = anti
    out["duplicate_2d"] = np.full(m, np.nan)  # filled from the rectangles by the caller that has them
    if m > 1:
        d = grasp_distance(poses, poses)
        np.fill_diagonal(d, np.inf)
        out["duplicate"] = d.min(1)
        out["copy"] = (d + np.abs(widths[:, None] - widths[None]) / COPY_WIDTH_SCALE).min(1)
    else:
        out["duplicate"] = out["copy"] = np.full(m, 100.0)
    centres = grasp_centres(poses)
    sight = centres / np.maximum(np.linalg.norm(centres, axis=1, keepdims=True), 1e-9)
    out["facing"] = -np.einsum("mi,mi->m", poses[:, :3, 2], sight)
    return out
