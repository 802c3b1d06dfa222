"""The 7-D grasp vector ``[omega, u, 2 w / 0.202 - 1]`` and its conversion to poses and widths."""

from __future__ import annotations

import numpy as np
import torch
from scipy.spatial.distance import cdist

from model.geometry.se3 import Array, exp_se3, log_se3

WIDTH_SCALE = 0.202  # m: the width that normalises to +1 (DESIGN.md)
MAX_WIDTH = 0.2021  # m: Robotiq 2F-140 opening (202.1 mm); wider grasps are dropped


def normalize_width(width: Array) -> Array:
    """Opening width in metres -> the 7th grasp coordinate in [-1, 1]."""
    return 2 * width / WIDTH_SCALE - 1


def denormalize_width(value: Array) -> Array:
    """The 7th grasp coordinate -> opening width in metres."""
    return (value + 1) * WIDTH_SCALE / 2


def poses_to_vectors(poses: Array, widths: Array) -> Array:
    """Poses ``(..., 4, 4)`` and widths ``(...)`` -> grasp vectors ``(..., 7)``."""
    xi = log_se3(poses)
    w = normalize_width(widths)[..., None]
    if isinstance(xi, torch.Tensor):
        return torch.cat([xi, w.to(xi.dtype)], -1)
    return np.concatenate([xi, np.asarray(w, dtype=xi.dtype)], -1)


def vectors_to_poses(vectors: Array) -> tuple[Array, Array]:
    """Grasp vectors ``(..., 7)`` -> (poses ``(..., 4, 4)``, widths ``(...)`` in metres)."""
    return exp_se3(vectors[..., :6]), denormalize_width(vectors[..., 6])


def canonical_poses(poses: np.ndarray) -> np.ndarray:
    """The same physical grasps with the closing axis pointing to camera +x (a 180° turn about the approach axis).

    A parallel-jaw gripper is symmetric under that turn, so each grasp has two poses; the datasets
    store either at random (about half each, in the real samples too), which makes the rotation
    vector's z part bimodal and, through ``u = V(ω)⁻¹ t``, the translation part too. Training on
    one representative per grasp removes that ambiguity; the physical grasps are unchanged.
    """
    out = np.array(poses, dtype=np.float64, copy=True)
    flip = out[..., 0, 0] < 0  # closing axis (column 0) has a negative camera-x component
    out[flip, :3, 0] *= -1
    out[flip, :3, 1] *= -1
    return out


def twin_poses(poses: np.ndarray) -> np.ndarray:
    """Each grasp's 180° twin about its approach axis (closing and y axes negated): the same physical grasp."""
    out = np.array(poses, dtype=np.float64, copy=True)
    out[..., :3, 0] *= -1
    out[..., :3, 1] *= -1
    return out


def twin_vectors(vectors: np.ndarray) -> np.ndarray:
    """Grasp vectors ``(M, 7)`` of the twins of the grasps ``vectors`` describe (canonical log, same width)."""
    poses, widths = vectors_to_poses(np.asarray(vectors, dtype=np.float64))
    return poses_to_vectors(twin_poses(poses), widths)


# -- the "centred" diffusion space: rotation vector, grasp centre relative to the scene, width --------
CENTRE_Z = 0.15575  # m: middle of the closing volume along the approach axis ((0.1155 + 0.196) / 2)
TRANSLATION_SCALE = 5.0  # 0.2 m from the scene centre -> 1.0
REPRESENTATIONS = ("se3", "centred")


def poses_to_centred(poses: np.ndarray, widths: np.ndarray, origin: np.ndarray) -> np.ndarray:
    """``(N, 7)`` ``[ω, 5·(c − origin), 2w/0.202 − 1]``: ``c`` the closing-volume centre, ``origin`` the scene's mean point.

    Unlike the se(3) log (``u = V(ω)⁻¹ t``), the position part does not depend on the rotation, so
    an error in the yaw — the hardest coordinate, one grasp having many valid yaws — no longer
    throws the grasp across the scene; it is centred on the scene and scaled to about unit spread.
    """
    from scipy.spatial.transform import Rotation

    poses = np.asarray(poses, np.float64)
    omega = Rotation.from_matrix(poses[:, :3, :3]).as_rotvec()
    centre = poses[:, :3, 3] + CENTRE_Z * poses[:, :3, 2]
    return np.concatenate([omega, (centre - np.asarray(origin, np.float64)) * TRANSLATION_SCALE,
                           normalize_width(np.asarray(widths, np.float64))[:, None]], 1)


def centred_to_poses(vectors: np.ndarray, origin: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of :func:`poses_to_centred`: poses ``(N, 4, 4)`` and widths ``(N,)`` in metres."""
    from scipy.spatial.transform import Rotation

    v = np.asarray(vectors, np.float64)
    R = Rotation.from_rotvec(v[:, :3]).as_matrix()
    centre = v[:, 3:6] / TRANSLATION_SCALE + np.asarray(origin, np.float64)
    poses = np.zeros((len(v), 4, 4))
    poses[:, :3, :3] = R
    poses[:, :3, 3] = centre - CENTRE_Z * R[:, :, 2]
    poses[:, 3, 3] = 1.0
    return poses, denormalize_width(v[:, 6])


def twin_distance_matrix(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``(len(a), len(b))`` distances between 7-D grasp vectors, each the smaller of the distance to ``b``'s grasp and to
    its twin (the same parallel-jaw grasp turned 180 degrees about its approach axis)."""
    return np.minimum(cdist(a, b), cdist(a, twin_vectors(b)))
