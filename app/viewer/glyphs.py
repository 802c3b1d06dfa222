"""Gripper markers as one instanced mesh: arrays for viser's batched meshes, and their colours.

One marker mesh (the metrics' marker at the 0.140 m reference width) is instanced per grasp;
the instance scale ``(width / 0.140, 1, 1)`` opens the fingers to each grasp's width, exactly as
the marker's finger positions scale with width.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from model.geometry.gripper import REFERENCE_WIDTH, gripper_mesh

COLOURS = {
    "denoising": (120, 170, 255),
    "collision": (230, 60, 50),
    "empty": (150, 150, 150),
    "target": (40, 200, 90),
    "free": (40, 200, 90),
    "other object": (255, 160, 30),
    "elsewhere": (200, 200, 90),
    "compare": (200, 80, 230),
    "selected": (255, 255, 255),
    "ground truth": (80, 220, 230),
}
MIN_SCALE = 0.05  # a closed gripper still shows its fingers


def marker() -> tuple[np.ndarray, np.ndarray]:
    """Vertices ``(V, 3)`` float32 and faces ``(F, 3)`` uint32 of the reference-width marker."""
    mesh = gripper_mesh(REFERENCE_WIDTH)
    return mesh.vertices.astype(np.float32), mesh.faces.astype(np.uint32)


def instances(poses: np.ndarray, widths: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-grasp ``wxyz`` ``(M, 4)``, positions ``(M, 3)`` and scales ``(M, 3)`` for poses ``(M, 4, 4)``."""
    poses = np.asarray(poses, dtype=np.float64)
    if poses.shape[0] == 0:
        return np.zeros((0, 4), np.float32), np.zeros((0, 3), np.float32), np.zeros((0, 3), np.float32)
    xyzw = Rotation.from_matrix(poses[:, :3, :3]).as_quat()
    wxyz = np.concatenate([xyzw[:, 3:], xyzw[:, :3]], 1)
    scales = np.ones((poses.shape[0], 3))
    scales[:, 0] = np.maximum(np.asarray(widths, dtype=np.float64) / REFERENCE_WIDTH, MIN_SCALE)
    return wxyz.astype(np.float32), poses[:, :3, 3].astype(np.float32), scales.astype(np.float32)


def colours(labels: list[str]) -> np.ndarray:
    """``(M, 3)`` uint8 colours for per-grasp labels (keys of :data:`COLOURS`)."""
    return np.array([COLOURS[label] for label in labels], dtype=np.uint8).reshape(-1, 3)


GREY = np.array([150, 150, 150], dtype=np.float64)
GREYED = 0.75  # how far a greyed gripper's colour moves towards grey: its check is still readable


def greyed(colours: np.ndarray) -> np.ndarray:
    """``colours`` washed towards grey: grasps shown although no object matched the prompt."""
    c = np.asarray(colours, dtype=np.float64)
    return np.round(c + GREYED * (GREY - c)).astype(np.uint8).reshape(-1, 3)
