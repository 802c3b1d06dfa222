"""The one depth convention that maps a 2D grasp rectangle + depth to a 6-DoF pose, and back.

Shared by the synthetic generator (which writes rectangles and their 6-DoF truth) and the 2D->6D
lifting pipeline (which must reproduce that truth). Everything here is pure and vectorised.

Camera (DESIGN.md): pinhole, square pixels, field of view ``FOV_DEG`` = 55 degrees across the
image width, principal point at the image centre. Pixel coordinates are continuous: pixel
column ``c`` / row ``r`` covers ``[c, c+1) x [r, r+1)``, its centre is ``(c + 0.5, r + 0.5)``, so
``cx = width / 2`` and ``cy = height / 2``. A depth map value is the camera-frame **z** (metres,
not the ray length) of the surface seen through that pixel's centre.

Rectangle ``[x, y, w, h, theta]`` (the Grasp-Anything row without its quality):

- ``(x, y)`` the centre in pixels, ``Z`` the depth there (the lifter interpolates it);
  the surface point is ``c = Z * K^-1 [x, y, 1]``.
- approach axis (grasp +z) = the viewing ray through the centre, ``a = c / |c|``.
- ``theta`` (degrees) is the image direction of the closing axis, measured from image +x
  towards image +y (down), as Grasp-Anything stores it (its loaders negate it to get the
  counter-clockwise angle); it is taken modulo 180 into (-90, 90].
  The closing axis (grasp +x) is the unit vector perpendicular to ``a`` in the plane spanned by
  ``a`` and ``(cos theta, sin theta, 0)``, so it projects exactly onto that image direction;
  its sign is the one with a positive image component. Grasp +y = ``a x e``.
- depth convention: the fingertips (grasp z = ``FINGER_TIP`` = 0.196) sit
  ``FINGERTIP_BEYOND_SURFACE`` = 0.02 m **behind** the surface point along the ray, so the
  palm (the pose origin) is ``PALM_OFFSET`` = 0.196 - 0.02 = 0.176 m in front of the surface:
  ``palm = c - PALM_OFFSET * a``. The surface point lies inside the closing volume
  (grasp z = 0.176, between 0.1155 and 0.196).
- width (metres) = ``w * Z / f``: the pixel width at the centre's depth ``Z``; ``h`` is the
  finger-pad size ``PAD_SIZE`` = 0.02 m at that depth (``h * Z / f``) and carries no information.
"""

from __future__ import annotations

import math

import numpy as np

from model.geometry.gripper import FINGER_TIP

FOV_DEG = 55.0
IMAGE_SIZE = 416
FINGERTIP_BEYOND_SURFACE = 0.02  # m: fingertips this far behind the surface point, along the ray
PALM_OFFSET = FINGER_TIP - FINGERTIP_BEYOND_SURFACE  # 0.176 m: palm in front of the surface point
PAD_SIZE = 0.02  # m: the rectangle's h, the finger-pad size


def focal_length(width: int = IMAGE_SIZE, fov_deg: float = FOV_DEG) -> float:
    """Focal length in pixels for a horizontal field of view ``fov_deg`` over ``width`` pixels."""
    return (width / 2.0) / math.tan(math.radians(fov_deg) / 2.0)


def intrinsics(width: int = IMAGE_SIZE, height: int | None = None, fov_deg: float = FOV_DEG) -> np.ndarray:
    """The 3x3 camera matrix: square pixels, principal point at the image centre."""
    height = width if height is None else height
    f = focal_length(width, fov_deg)
    return np.array([[f, 0.0, width / 2.0], [0.0, f, height / 2.0], [0.0, 0.0, 1.0]])


def back_project(x: np.ndarray, y: np.ndarray, depth: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Pixel coordinates and z-depths -> camera-frame points ``(..., 3)``."""
    x, y, depth = np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float), np.asarray(depth, float))
    return np.stack([(x - K[0, 2]) / K[0, 0] * depth, (y - K[1, 2]) / K[1, 1] * depth, depth], -1)


def project(points: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Camera-frame points ``(..., 3)`` -> pixel coordinates ``(..., 2)``."""
    p = np.asarray(points, float)
    return np.stack([K[0, 0] * p[..., 0] / p[..., 2] + K[0, 2], K[1, 1] * p[..., 1] / p[..., 2] + K[1, 2]], -1)


def _normalize(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def wrap_theta(theta_deg: np.ndarray) -> np.ndarray:
    """An angle in degrees taken modulo 180 into (-90, 90] (a rectangle is symmetric)."""
    t = np.mod(np.asarray(theta_deg, float) + 90.0, 180.0) - 90.0
    return np.where(t == -90.0, 90.0, t)


def rect_to_pose(rects: np.ndarray, depth: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rectangles ``(N, 5)`` ``[x, y, w, h, theta_deg]`` and centre z-depths ``(N,)`` -> poses ``(N, 4, 4)``, widths ``(N,)``."""
    rects = np.atleast_2d(np.asarray(rects, float))
    depth = np.asarray(depth, float).reshape(-1)
    x, y, w, _, theta = rects.T
    c = back_project(x, y, depth, K)
    a = _normalize(c)
    t = np.radians(theta)
    # image direction (cos t, sin t) at the centre -> 3D direction in the z = Z plane
    d = np.stack([np.cos(t) / K[0, 0], np.sin(t) / K[1, 1], np.zeros_like(t)], -1)
    e = _normalize(d - np.einsum("ni,ni->n", d, a)[:, None] * a)
    yax = np.cross(a, e)
    poses = np.zeros((len(x), 4, 4))
    poses[:, :3, 0], poses[:, :3, 1], poses[:, :3, 2] = e, yax, a
    poses[:, :3, 3] = c - PALM_OFFSET * a
    poses[:, 3, 3] = 1.0
    widths = w * depth / K[0, 0]
    return poses, widths


def pose_centre(poses: np.ndarray) -> np.ndarray:
    """The surface point a pose was lifted from: ``PALM_OFFSET`` along its approach axis."""
    poses = np.asarray(poses, float)
    return poses[..., :3, 3] + PALM_OFFSET * poses[..., :3, 2]


def pose_to_rect(poses: np.ndarray, widths: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Poses ``(N, 4, 4)`` and widths ``(N,)`` -> rectangles ``(N, 5)`` ``[x, y, w, h, theta_deg]``.

    Exact inverse of ``rect_to_pose`` for poses whose approach axis is the viewing ray through
    ``pose_centre`` (use ``describable`` to check); for others it is the rectangle of the centre.
    """
    poses = np.asarray(poses, float).reshape(-1, 4, 4)
    widths = np.asarray(widths, float).reshape(-1)
    c = pose_centre(poses)
    e = poses[:, :3, 0]
    uv = project(c, K)
    z = c[:, 2]
    # image direction of e at the centre: derivative of the projection along e
    du = K[0, 0] * (e[:, 0] * z - c[:, 0] * e[:, 2]) / z**2
    dv = K[1, 1] * (e[:, 1] * z - c[:, 1] * e[:, 2]) / z**2
    theta = wrap_theta(np.degrees(np.arctan2(dv, du)))
    w = widths * K[0, 0] / z
    h = np.full_like(w, PAD_SIZE) * K[0, 0] / z
    return np.stack([uv[:, 0], uv[:, 1], w, h, theta], -1)


def describable(poses: np.ndarray, tol_deg: float = 1e-3) -> np.ndarray:
    """``(N,)`` bool: the approach axis runs along the viewing ray through the pose's centre."""
    poses = np.asarray(poses, float).reshape(-1, 4, 4)
    ray = _normalize(pose_centre(poses))
    cos = np.clip(np.einsum("ni,ni->n", ray, poses[:, :3, 2]), -1.0, 1.0)
    return np.degrees(np.arccos(cos)) <= tol_deg
