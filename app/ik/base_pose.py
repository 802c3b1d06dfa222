"""Where the robot stands: the camera's pose in the robot base frame (a hand-eye calibration result).

Stored as JSON ``{"T_base_camera": [[...4 rows...]]}``. The default puts the base at the near
edge of the table with the camera mounted above it: 0.1 m in front of the base, 0.8 m up, looking
forward (base +x) and 45° down, so the middle of a demo scene (0.15 m below, 0.65 m ahead of the
camera) sits 0.45 m in front of the base and 0.23 m above it, and grasps that approach from the
camera side approach away from the base, as an arm reaching over a table does.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from model.io.atomic import write_atomic
from model.io.json_record import read_json
from model.errors import InputError

_C = _S = np.sqrt(0.5)
DEFAULT_T_BASE_CAMERA = np.array(
    [
        [0.0, -_S, _C, 0.1],  # columns: camera x (image right), y (image down), z (optical axis) in the base frame
        [-1.0, 0.0, 0.0, 0.0],
        [0.0, -_C, -_S, 0.8],
        [0.0, 0.0, 0.0, 1.0],
    ]
)


def check_transform(T: object, what: str = "T_base_camera") -> np.ndarray:
    """A finite rigid 4x4 transform, or a clear error."""
    try:
        arr = np.asarray(T, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{what} must be a 4x4 array of numbers") from None
    if arr.shape != (4, 4) or not np.isfinite(arr).all():
        raise InputError(f"{what} must be a finite 4x4 array, got shape {arr.shape}")
    R = arr[:3, :3]
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-4) or np.linalg.det(R) < 0 or not np.allclose(arr[3], [0, 0, 0, 1]):
        raise InputError(f"{what} is not a rigid transform (rotation block must be orthonormal with det +1, last row 0 0 0 1)")
    return arr


def load_base_pose(path: str | os.PathLike) -> np.ndarray:
    """``T_base_camera`` from a JSON file."""
    p = Path(path)
    data = read_json(p, "base pose file")
    if not isinstance(data, dict) or "T_base_camera" not in data:
        raise InputError(f'{p}: expected {{"T_base_camera": 4x4}}')
    return check_transform(data["T_base_camera"])


def save_base_pose(path: str | os.PathLike, T_base_camera: np.ndarray) -> Path:
    T = check_transform(T_base_camera)
    payload = json.dumps({"T_base_camera": T.tolist()}, indent=1).encode()
    return write_atomic(path, lambda fh: fh.write(payload))
