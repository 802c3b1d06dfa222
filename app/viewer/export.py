"""A viewer result as a downloadable file: JSON (settings, metrics, ranked grasps) or NPZ (arrays).

Both hold the grasps best first in the camera frame, so a script can take the first rows.
"""

from __future__ import annotations

import io
import json
from dataclasses import asdict

import numpy as np

from app.viewer.result import Result
from model.errors import LGrasp6DError

FORMATS = ("json", "npz")


def export_bytes(r: Result | None, scene_id: str | None, fmt: str) -> tuple[str, bytes]:
    """The ranked grasps as ``(filename, bytes)`` in JSON or NPZ (poses, widths, vectors, support, score, checks)."""
    if r is None:
        raise LGrasp6DError("nothing to export yet: run a detection first")
    stem = f"{scene_id}-grasps" if scene_id is not None else "grasps"
    det, order = r.detection, r.order
    if fmt == "json":
        payload = {
            "scene": scene_id,
            "settings": asdict(r.settings),
            "evaluator": r.delivery.evaluator,
            "raw_metrics": r.raw_metrics,
            "frame": "camera (x right, y down, z forward), metres",
            "metrics": r.metrics,
            "grasps": r.ranked(),
        }
        return f"{stem}.json", json.dumps(payload, indent=1).encode()
    if fmt == "npz":
        buf = io.BytesIO()
        np.savez(
            buf,
            poses=det.poses[order],
            widths=det.widths[order],
            vectors=det.vectors[order],
            support=r.support[order],
            score=r.delivery.verdicts.score[order],
            passed=r.delivery.verdicts.passed[order],
            checks=np.array([r.checks.label(int(i)) for i in order]),
        )
        return f"{stem}.npz", buf.getvalue()
    raise LGrasp6DError(f"unknown export format {fmt!r} ({' or '.join(FORMATS)})")
