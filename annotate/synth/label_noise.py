"""Realistic 2D grasp-label errors, planted on purpose with the truth kept (``synth --label-noise P``).

Real Grasp-Anything rectangles are noisy in a few recurring ways; each kind here is one of them:

* ``other_object``: a rectangle copied from another object of the image (a label on the wrong object);
* ``off_object``: the centre moved 6–40 px off the object's mask (onto the table or a neighbour);
* ``angle``: the closing direction turned by 30°–90°, where that changes what it spans: the object's
  chord through the centre along the new direction is 1.3x longer or shorter than along the old,
  and (when the generator can tell, ``fits``) the turned rectangle is no longer one its own rule
  would draw (on a round part a turned grasp is still a good grasp, not a label error);
* ``width_small`` / ``width_large``: the opening 0.2–0.45x / 2–3x what it was;
* ``near_duplicate``: a copy of another of the object's rectangles, jittered by a pixel and a few degrees.

A row of an object is planted with probability ``rate`` (the count per object is rounded
stochastically, so the whole run has the asked rate); planted rows replace clean ones in place, so
row numbers stay those of ``grasp_label_positive/``. The record (:class:`PlantedError`) is the
truth a review tool is measured against, kept in ``label_noise.json`` beside the labels. Every
draw comes from the scene's own noise generator, so the same seed gives the same bytes, and the
clean data of a run does not change with the rate.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from scipy import ndimage

from annotate.lift.lift_convention import wrap_theta
from model.io.atomic import write_atomic
from model.io.json_record import read_entries
from model.errors import InputError

KINDS = ("other_object", "off_object", "angle", "width_small", "width_large", "near_duplicate")
TRUTH_FILE = "label_noise.json"
FORMAT = "lgrasp6d-label-noise/1"
NOISE_STREAM = 1000  # the third key of a scene's noise generator (the layout generators use at most 3 keys below it)
OFF_OBJECT_PX = (6.0, 40.0)
ANGLE_DEG = (30.0, 90.0)
ANGLE_CHORD_CHANGE = 1.3
ANGLE_TRIES = 8
WIDTH_SMALL = (0.2, 0.45)
WIDTH_LARGE = (2.0, 3.0)


@dataclass(frozen=True)
class PlantedError:
    """One planted label error: ``grasp_label_positive/{scene}_{object}.pt`` row ``row`` is wrong by ``kind``."""

    scene: str
    object: int
    row: int
    kind: str


def noise_rng(seed: int, index: int) -> np.random.Generator:
    """Scene ``index`` of run ``seed``'s generator for label noise, independent of its layout generator."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), int(index), NOISE_STREAM]))


def check_rate(rate: float) -> float:
    """``rate`` as a float in [0, 1), or InputError."""
    if not isinstance(rate, (int, float)) or not 0.0 <= float(rate) < 1.0:
        raise InputError(f"--label-noise must be a share of the labels in [0, 1), e.g. 0.1, got {rate!r}")
    return float(rate)


def _off_object_centre(mask: np.ndarray, rng: np.random.Generator) -> tuple[float, float] | None:
    """A pixel centre 6–40 px from the object's mask (None when the image has no such pixel)."""
    distance = ndimage.distance_transform_edt(~mask)
    rows, cols = np.nonzero((distance >= OFF_OBJECT_PX[0]) & (distance <= OFF_OBJECT_PX[1]))
    if rows.size == 0:
        return None
    k = int(rng.integers(rows.size))
    return float(cols[k]) + rng.uniform(0.0, 1.0), float(rows[k]) + rng.uniform(0.0, 1.0)


def chord(mask: np.ndarray, x: float, y: float, theta_deg: float, reach: float = 300.0) -> float:
    """Pixels of the mask's run through ``(x, y)`` along direction ``theta`` (0 when the centre is off the mask)."""
    t = np.arange(-reach, reach + 0.25, 0.5)
    a = np.radians(theta_deg)
    cols = np.floor(x + t * np.cos(a)).astype(int)
    rows = np.floor(y + t * np.sin(a)).astype(int)
    h, w = mask.shape
    inside = (cols >= 0) & (cols < w) & (rows >= 0) & (rows < h)
    on = np.zeros(len(t), bool)
    on[inside] = mask[rows[inside], cols[inside]]
    mid = len(t) // 2
    if not on[mid]:
        return 0.0
    off = np.nonzero(~on)[0]
    lo = off[off < mid].max() + 1 if (off < mid).any() else 0
    hi = off[off > mid].min() - 1 if (off > mid).any() else len(t) - 1
    return float((hi - lo + 1) * 0.5)


Fits = Callable[[int, np.ndarray], bool]  # (object, row) -> the row is still a label the generator would draw


def _turned(row: np.ndarray, mask: np.ndarray, rng: np.random.Generator, fits: Fits | None, obj: int) -> float | None:
    """A new angle 30°–90° off whose chord differs from the old one's by ``ANGLE_CHORD_CHANGE`` and that no longer fits."""
    before = chord(mask, row[1], row[2], row[5])
    for _ in range(ANGLE_TRIES):
        theta = float(wrap_theta(row[5] + rng.choice([-1.0, 1.0]) * rng.uniform(*ANGLE_DEG)))
        after = chord(mask, row[1], row[2], theta)
        if before > 0 and after > 0 and max(after / before, before / after) >= ANGLE_CHORD_CHANGE:
            turned = row.copy()
            turned[5] = theta
            if fits is None or not fits(obj, turned):
                return theta
    return None


def _corrupt(kind: str, row: np.ndarray, own: np.ndarray, clean: np.ndarray, others: list[np.ndarray],
             mask: np.ndarray, rng: np.random.Generator, fits: Fits | None = None, obj: int = 0) -> np.ndarray | None:
    """Row ``row`` ``[quality, x, y, w, h, theta]`` made wrong by ``kind`` (None: this kind cannot apply here)."""
    out = row.copy()
    if kind == "other_object":
        donors = [r for r in others if len(r)]
        if not donors:
            return None
        donor = donors[int(rng.integers(len(donors)))]
        out[1:] = donor[int(rng.integers(len(donor))), 1:]
    elif kind == "off_object":
        centre = _off_object_centre(mask, rng)
        if centre is None:
            return None
        out[1], out[2] = centre
    elif kind == "angle":
        theta = _turned(row, mask, rng, fits, obj)
        if theta is None:
            return None
        out[5] = theta
    elif kind == "width_small":
        out[3] = row[3] * rng.uniform(*WIDTH_SMALL)
    elif kind == "width_large":
        out[3] = row[3] * rng.uniform(*WIDTH_LARGE)
    elif kind == "near_duplicate":
        if len(clean) == 0:
            return None
        source = own[int(clean[int(rng.integers(len(clean)))])]
        out[1:] = source[1:]
        out[1:3] += rng.uniform(-1.0, 1.0, 2)
        out[3] *= 1.0 + rng.uniform(-0.03, 0.03)
        out[5] = wrap_theta(source[5] + rng.uniform(-3.0, 3.0))
    else:
        raise InputError(f"unknown label-noise kind {kind!r}; one of {', '.join(KINDS)}")
    return out


def plant(scene: str, rects: list[np.ndarray], masks: list[np.ndarray], rate: float,
          rng: np.random.Generator, fits: Fits | None = None) -> tuple[list[np.ndarray], list[PlantedError]]:
    """Each object's rows ``(N, 6)`` with planted errors, and the record of every planted row.

    ``masks[i]`` is object ``i``'s image mask (for ``off_object``); the other objects' clean rows
    are the donors of ``other_object``, the object's own unplanted rows those of ``near_duplicate``;
    ``fits(i, row)`` says whether a row is still a good label of object ``i`` (for ``angle``).
    """
    rate = check_rate(rate)
    out = [np.asarray(r, np.float32).copy() for r in rects]
    planted: list[PlantedError] = []
    if rate == 0.0:
        return out, planted
    for i, own in enumerate(rects):
        n = len(own)
        k = min(n, int(np.floor(rate * n + rng.uniform())))
        if k == 0:
            continue
        rows = np.sort(rng.choice(n, k, replace=False))
        clean = np.setdiff1d(np.arange(n), rows)
        others = [r for j, r in enumerate(rects) if j != i]
        for r in rows:
            for kind in rng.permutation(KINDS):  # a random kind; the next one where it cannot apply
                bad = _corrupt(str(kind), np.asarray(own[r], np.float64), np.asarray(own, np.float64), clean, others,
                               masks[i], rng, fits, i)
                if bad is not None:
                    out[i][r] = bad
                    planted.append(PlantedError(scene, i, int(r), str(kind)))
                    break
    return out, planted


def write_truth(root: str | os.PathLike, rate: float, seed: int, planted: list[PlantedError]) -> Path:
    """``ROOT/label_noise.json``: merged with what is there for other scenes, sorted, so a re-run writes the same bytes."""
    path = Path(root) / TRUTH_FILE
    ours = {e.scene for e in planted}
    kept = [e for e in read_truth(root) if e.scene not in ours] if path.is_file() else []
    errors = sorted(kept + list(planted), key=lambda e: (e.scene, e.object, e.row))
    doc = {"format": FORMAT, "rate": float(rate), "seed": int(seed), "kinds": list(KINDS),
           "errors": [asdict(e) for e in errors]}
    data = (json.dumps(doc, indent=1, sort_keys=True) + "\n").encode()
    return write_atomic(path, lambda fh: fh.write(data))


def read_truth(root: str | os.PathLike) -> list[PlantedError]:
    """The planted errors recorded under ``root`` (InputError when the file is missing or not ours)."""
    return read_entries(Path(root) / TRUTH_FILE, FORMAT, "errors",
                        lambda e: PlantedError(str(e["scene"]), int(e["object"]), int(e["row"]), str(e["kind"])),
                        "label-noise record", "make the set with `lgrasp6d synth --label-noise P`")
