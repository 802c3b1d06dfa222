"""Batched SE(3) exponential and logarithm in the 7-D grasp representation of DESIGN.md.

The tangent vector is ``[omega, u]``: ``omega`` the rotation vector (so(3) log) and
``u = V(omega)^-1 t``. One torch implementation serves both torch and numpy callers (numpy
arrays are computed in float64 and returned as numpy), so the two can never disagree.
Stable at theta ~ 0 (Taylor series) and theta ~ pi (rotation log through a quaternion).
"""

from __future__ import annotations

from typing import TypeVar

import numpy as np
import torch

Array = TypeVar("Array", np.ndarray, torch.Tensor)

_SMALL = 1e-4  # below this angle (rad) the closed forms are replaced by their Taylor series


def _skew(w: torch.Tensor) -> torch.Tensor:
    zero = torch.zeros_like(w[..., 0])
    x, y, z = w[..., 0], w[..., 1], w[..., 2]
    return torch.stack(
        [torch.stack([zero, -z, y], -1), torch.stack([z, zero, -x], -1), torch.stack([-y, x, zero], -1)], -2
    )


def _coefficients(theta: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """A = sin t / t, B = (1 - cos t) / t^2, C = (t - sin t) / t^3, each with its small-angle series."""
    small = theta < _SMALL
    t = torch.where(small, torch.ones_like(theta), theta)
    t2 = theta * theta
    a = torch.where(small, 1 - t2 / 6 + t2 * t2 / 120, torch.sin(t) / t)
    b = torch.where(small, 0.5 - t2 / 24 + t2 * t2 / 720, (1 - torch.cos(t)) / (t * t))
    c = torch.where(small, 1 / 6 - t2 / 120 + t2 * t2 / 5040, (t - torch.sin(t)) / (t * t * t))
    return a, b, c


def _exp(xi: torch.Tensor) -> torch.Tensor:
    omega, u = xi[..., :3], xi[..., 3:6]
    theta = torch.linalg.norm(omega, dim=-1)
    a, b, c = (x[..., None, None] for x in _coefficients(theta))
    w = _skew(omega)
    w2 = w @ w
    eye = torch.eye(3, dtype=xi.dtype, device=xi.device).expand_as(w)
    rot = eye + a * w + b * w2
    v = eye + b * w + c * w2
    out = torch.zeros(xi.shape[:-1] + (4, 4), dtype=xi.dtype, device=xi.device)
    out[..., :3, :3] = rot
    out[..., :3, 3] = (v @ u[..., None])[..., 0]
    out[..., 3, 3] = 1
    return out


def _rotation_log(rot: torch.Tensor) -> torch.Tensor:
    """so(3) log via Shepperd's quaternion extraction: well conditioned for every angle up to pi."""
    m = rot
    tr = m[..., 0, 0] + m[..., 1, 1] + m[..., 2, 2]
    # Four candidate quaternions (w, x, y, z) scaled by 4*q_k; pick the one with the largest |q_k|.
    cands = torch.stack(
        [
            torch.stack([1 + tr, m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]], -1),
            torch.stack([m[..., 2, 1] - m[..., 1, 2], 1 + 2 * m[..., 0, 0] - tr, m[..., 0, 1] + m[..., 1, 0], m[..., 0, 2] + m[..., 2, 0]], -1),
            torch.stack([m[..., 0, 2] - m[..., 2, 0], m[..., 0, 1] + m[..., 1, 0], 1 + 2 * m[..., 1, 1] - tr, m[..., 1, 2] + m[..., 2, 1]], -1),
            torch.stack([m[..., 1, 0] - m[..., 0, 1], m[..., 0, 2] + m[..., 2, 0], m[..., 1, 2] + m[..., 2, 1], 1 + 2 * m[..., 2, 2] - tr], -1),
        ],
        -2,
    )
    diag = torch.stack([tr, m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]], -1)
    best = diag.argmax(-1)
    q = torch.gather(cands, -2, best[..., None, None].expand(best.shape + (1, 4)))[..., 0, :]
    q = q / torch.linalg.norm(q, dim=-1, keepdim=True)
    q = torch.where(q[..., :1] < 0, -q, q)  # w >= 0: the angle lies in [0, pi]
    qw, qv = q[..., 0], q[..., 1:]
    sin_half = torch.linalg.norm(qv, dim=-1)
    theta = 2 * torch.atan2(sin_half, qw)
    small = sin_half < _SMALL
    safe = torch.where(small, torch.ones_like(sin_half), sin_half)
    scale = torch.where(small, 2 / qw * (1 + sin_half**2 / (6 * qw * qw)), theta / safe)
    return qv * scale[..., None]


def _log(mat: torch.Tensor) -> torch.Tensor:
    omega = _rotation_log(mat[..., :3, :3])
    theta = torch.linalg.norm(omega, dim=-1)
    small = theta < _SMALL
    t = torch.where(small, torch.ones_like(theta), theta)
    a, b, _ = _coefficients(theta)
    # V^-1 = I - W/2 + D W^2 with D = (1 - A / (2B)) / theta^2.
    d = torch.where(small, 1 / 12 + theta**2 / 720 + theta**4 / 30240, (1 - a / (2 * b)) / (t * t))
    w = _skew(omega)
    eye = torch.eye(3, dtype=mat.dtype, device=mat.device).expand_as(w)
    v_inv = eye - 0.5 * w + d[..., None, None] * (w @ w)
    u = (v_inv @ mat[..., :3, 3:4])[..., 0]
    return torch.cat([omega, u], -1)


def exp_se3(xi: Array) -> Array:
    """Tangent vectors ``(..., 6)`` -> homogeneous transforms ``(..., 4, 4)``."""
    if isinstance(xi, torch.Tensor):
        return _exp(xi)
    return _exp(torch.as_tensor(np.asarray(xi, dtype=np.float64))).numpy()


def log_se3(mat: Array) -> Array:
    """Homogeneous transforms ``(..., 4, 4)`` -> tangent vectors ``(..., 6)`` (rotation vector first)."""
    if isinstance(mat, torch.Tensor):
        return _log(mat)
    return _log(torch.as_tensor(np.asarray(mat, dtype=np.float64))).numpy()
