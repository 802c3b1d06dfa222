"""Offline pictures of a scene with gripper markers: the camera view and an oblique side view, side by side.

:func:`render_grasps` is a pure function (arrays in, a Pillow image out; no display, no files):
the scene's coloured points are splatted far-to-near, then every grasp is drawn as the four
segments of the DESIGN.md marker (palm stem, cross bar, two fingers at the grasp's width) in a
per-grasp colour. :func:`grasp_status` colours grasps by what they do -- collision with the
scene (the reference marker test) and, where masks are known, whether the closing volume holds
the prompted object. :func:`save_png` writes atomically. The CLI is ``lgrasp6d render``
(``app/commands/render.py``).

Left panel: the sensor's view (perspective from the camera origin, z forward, y down, so the
picture is what the camera saw), zoomed to fit the points. Right panel: an orthographic view
from the side: it looks down on the support plane (the points' least-variance axis) by
:data:`SIDE_ELEVATION_DEG`, orbited :data:`SIDE_AZIMUTH_DEG` about its normal from the camera's
side, which shows approach depth and grippers that float above or sink into the surface.
"""

from __future__ import annotations

import io
import math
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from model.io.atomic import write_atomic
from model.errors import InputError
from model.geometry.gripper import FINGER_TIP, HALF_SPAN, REFERENCE_WIDTH, STEM_TOP, gripper_collides
from model.evaluation.metrics import grasp_landing

PANEL_W, PANEL_H = 640, 480
HEADER_PX, FOOTER_PX = 26, 44  # the footer holds two legend rows
SIDE_AZIMUTH_DEG, SIDE_ELEVATION_DEG = 70.0, 30.0
NEAR = 0.02  # m: segments closer to the camera than this are clipped in the camera view
BACKGROUND = (34, 36, 42)
TEXT = (230, 230, 230)

# status -> (colour, legend label)
STATUS_STYLE: dict[str, tuple[tuple[int, int, int], str]] = {
    "target": ((60, 220, 90), "on target, collision-free"),
    "target-collides": ((255, 170, 40), "on target, collides"),
    "other": ((240, 60, 60), "on another object"),
    "none": ((90, 170, 255), "on no object"),
    "free": ((60, 220, 90), "collision-free"),
    "collides": ((240, 60, 60), "collides with the scene"),
}
PALETTE = [
    (31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
    (140, 86, 75), (227, 119, 194), (188, 189, 34), (23, 190, 207), (127, 127, 127),
]  # fmt: skip


def image_size() -> tuple[int, int]:
    """(width, height) of every picture :func:`render_grasps` makes: two panels plus header and footer."""
    return 2 * PANEL_W, HEADER_PX + PANEL_H + FOOTER_PX


def marker_segments(poses: np.ndarray, widths: np.ndarray) -> np.ndarray:
    """The marker's four segments per grasp in the camera frame: ``(M, 4, 2, 3)`` (stem, bar, left, right finger)."""
    poses = np.asarray(poses, np.float64).reshape(-1, 4, 4)
    widths = np.asarray(widths, np.float64).reshape(-1)
    x = HALF_SPAN * widths / REFERENCE_WIDTH
    z0 = np.zeros_like(x)
    local = np.stack(
        [
            np.stack([np.stack([z0, z0, z0], -1), np.stack([z0, z0, z0 + STEM_TOP], -1)], 1),
            np.stack([np.stack([-x, z0, z0 + STEM_TOP], -1), np.stack([x, z0, z0 + STEM_TOP], -1)], 1),
            np.stack([np.stack([-x, z0, z0 + STEM_TOP], -1), np.stack([-x, z0, z0 + FINGER_TIP], -1)], 1),
            np.stack([np.stack([x, z0, z0 + STEM_TOP], -1), np.stack([x, z0, z0 + FINGER_TIP], -1)], 1),
        ],
        1,
    )  # (M, 4, 2, 3)
    return np.einsum("mij,mskj->mski", poses[:, :3, :3], local) + poses[:, None, None, :3, 3]


def grasp_status(
    points: np.ndarray,
    poses: np.ndarray,
    widths: np.ndarray,
    masks: dict[int, np.ndarray] | None = None,
    target: int | None = None,
) -> list[str]:
    """Per grasp a key of :data:`STATUS_STYLE`.

    With a ``target`` that has a mask: "target" / "target-collides" (closing volume holds target
    points; collision-free or not), "other" (other objects' points only), "none". Otherwise
    "free" / "collides" (reference marker test against all points).
    """
    poses = np.asarray(poses, np.float64).reshape(-1, 4, 4)
    if len(poses) == 0:
        return []
    collides = gripper_collides(points, poses, widths)
    masks = masks or {}
    if target is None or target not in masks:
        return ["collides" if c else "free" for c in collides]
    on_target, on_other = grasp_landing(points, masks, target, poses, widths)
    out = []
    for t, o, c in zip(on_target, on_other, collides):
        out.append(("target-collides" if c else "target") if t else ("other" if o else "none"))
    return out


def _side_rotation(xyz: np.ndarray) -> np.ndarray:
    """World-to-view rotation (rows: right, down, forward) of the oblique view.

    The support plane's normal is the points' least-variance axis, turned towards the camera
    ("up"); the view looks down on that plane by :data:`SIDE_ELEVATION_DEG`, from the camera's
    side of the scene orbited by :data:`SIDE_AZIMUTH_DEG` about the normal.
    """
    centred = xyz - xyz.mean(0)
    _, _, vt = np.linalg.svd(centred[:: max(1, len(xyz) // 4096)], full_matrices=False)
    up = vt[2] / np.linalg.norm(vt[2])
    if up @ (-xyz.mean(0)) < 0:  # point towards the camera, which sees the upper side
        up = -up
    back = -xyz.mean(0)  # from the scene towards the camera
    h = back - (back @ up) * up
    if np.linalg.norm(h) < 1e-9:  # camera straight above the plane: any horizontal direction
        h = np.cross(up, [1.0, 0.0, 0.0]) if abs(up[0]) < 0.9 else np.cross(up, [0.0, 1.0, 0.0])
    h /= np.linalg.norm(h)
    az, el = math.radians(SIDE_AZIMUTH_DEG), math.radians(SIDE_ELEVATION_DEG)
    h = math.cos(az) * h + math.sin(az) * np.cross(up, h)  # Rodrigues about up (h is orthogonal to it)
    forward = -(math.cos(el) * h + math.sin(el) * up)  # from the eye into the scene
    right = np.cross(forward, up)
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    return np.stack([right, down, forward])


class _View:
    """Projects camera-frame points to panel pixels: ``camera`` (perspective) or ``side`` (orthographic)."""

    def __init__(self, kind: str, xyz: np.ndarray) -> None:
        self.kind = kind
        self.center = np.median(xyz, 0)
        self.rot = _side_rotation(xyz) if kind == "side" else np.eye(3)
        uv, _ = self._raw(xyz)
        lo, hi = np.percentile(uv, 0.5, 0), np.percentile(uv, 99.5, 0)
        span = np.maximum(hi - lo, 1e-6)
        self.scale = 0.86 * min(PANEL_W / span[0], PANEL_H / span[1])
        self.mid = (lo + hi) / 2

    def _raw(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self.kind == "camera":
            z = np.maximum(p[..., 2], NEAR)
            return p[..., :2] / z[..., None], p[..., 2]
        q = (p - self.center) @ self.rot.T
        return q[..., :2], q[..., 2]

    def project(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixel coordinates ``(..., 2)`` and depth ``(...)`` (larger = farther)."""
        uv, depth = self._raw(p)
        px = (uv - self.mid) * self.scale + np.array([PANEL_W / 2, PANEL_H / 2])
        return px, depth

    def clip(self, seg: np.ndarray) -> np.ndarray | None:
        """A segment ``(2, 3)`` cut to z >= NEAR for the camera view (None when wholly behind)."""
        if self.kind != "camera":
            return seg
        a, b = seg
        if a[2] < NEAR and b[2] < NEAR:
            return None
        if a[2] < NEAR or b[2] < NEAR:
            s = (NEAR - a[2]) / (b[2] - a[2])
            cut = a + s * (b - a)
            return np.stack([cut, b]) if a[2] < NEAR else np.stack([a, cut])
        return seg


def _font(size: int):
    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1
        return ImageFont.load_default()


def _panel(points: np.ndarray, segments: np.ndarray, colours: Sequence[tuple[int, int, int]], kind: str, point_px: int, label: str) -> Image.Image:
    img = Image.new("RGB", (PANEL_W, PANEL_H), BACKGROUND)
    draw = ImageDraw.Draw(img)
    xyz = points[:, :3]
    view = _View(kind, xyz)
    px, depth = view.project(xyz)
    rgb = np.clip(np.round(points[:, 3:6] * 255), 0, 255).astype(np.uint8) if points.shape[1] >= 6 else np.full((len(xyz), 3), 200, np.uint8)
    keep = (xyz[:, 2] > NEAR) if kind == "camera" else np.ones(len(xyz), bool)
    r = point_px / 2
    for i in np.argsort(-depth):  # far first, near points drawn over them
        if keep[i]:
            u, v = px[i]
            draw.rectangle([u - r, v - r, u + r, v + r], fill=tuple(int(c) for c in rgb[i]))
    # grippers over the cloud, far ones first
    if len(segments):
        _, gdepth = view.project(segments[:, 0, 0])  # palm depth
        for m in np.argsort(-gdepth):
            for seg in segments[m]:
                seg = view.clip(seg)
                if seg is None:
                    continue
                (u0, v0), (u1, v1) = view.project(seg)[0]
                draw.line([(u0, v0), (u1, v1)], fill=colours[m], width=2)
    draw.text((8, 6), label, fill=TEXT, font=_font(13))
    return img


def render_grasps(
    points: np.ndarray,
    poses: np.ndarray | None = None,
    widths: np.ndarray | None = None,
    *,
    colours: Sequence[tuple[int, int, int]] | None = None,
    title: str = "",
    legend: Sequence[tuple[tuple[int, int, int], str]] = (),
    point_px: int = 3,
) -> Image.Image:
    """The scene ``points`` ``(P, 6)`` (xyz m camera frame, rgb 0..1) with grasps ``poses`` ``(M, 4, 4)`` / ``widths`` ``(M,)``.

    ``colours``: one RGB 0..255 per grasp (default: all green). ``legend``: (colour, text) pairs
    written in the footer. Returns an RGB image of :func:`image_size`.
    """
    points = np.asarray(points, np.float64)
    if points.ndim != 2 or points.shape[1] not in (3, 6) or len(points) == 0:
        raise InputError(f"points must be a non-empty (P, 3) or (P, 6) array, got shape {points.shape}")
    if not np.isfinite(points).all():
        raise InputError("points contain NaN or inf")
    if poses is None:
        poses, widths = np.zeros((0, 4, 4)), np.zeros(0)
    poses = np.asarray(poses, np.float64)
    widths = np.asarray(widths, np.float64).reshape(-1)
    if poses.ndim != 3 or poses.shape[1:] != (4, 4) or widths.shape != (len(poses),):
        raise InputError(f"poses must be (M, 4, 4) with widths (M,), got {poses.shape} and {widths.shape}")
    if not (np.isfinite(poses).all() and np.isfinite(widths).all()):
        raise InputError("poses or widths contain NaN or inf")
    if colours is None:
        colours = [STATUS_STYLE["free"][0]] * len(poses)
    colours = [tuple(int(c) for c in col) for col in colours]
    if len(colours) != len(poses):
        raise InputError(f"{len(colours)} colours for {len(poses)} grasps")
    segments = marker_segments(poses, widths) if len(poses) else np.zeros((0, 4, 2, 3))
    width, height = image_size()
    out = Image.new("RGB", (width, height), BACKGROUND)
    out.paste(_panel(points, segments, colours, "camera", point_px, "camera view"), (0, HEADER_PX))
    out.paste(_panel(points, segments, colours, "side", point_px, f"side view ({SIDE_AZIMUTH_DEG:g} deg around, {SIDE_ELEVATION_DEG:g} deg above the support plane)"), (PANEL_W, HEADER_PX))
    draw = ImageDraw.Draw(out)
    draw.line([(PANEL_W, HEADER_PX), (PANEL_W, HEADER_PX + PANEL_H)], fill=(90, 90, 90), width=1)
    draw.text((8, 5), title, fill=TEXT, font=_font(14))
    x, y = 8, HEADER_PX + PANEL_H + 6
    font = _font(13)
    for colour, text in legend:
        step = 18 + int(draw.textlength(text, font=font)) + 20
        if x > 8 and x + step > width:  # wrap to the next row; what does not fit in the footer is left out
            x, y = 8, y + 19
        if y + 14 > height:
            break
        draw.rectangle([x, y + 2, x + 12, y + 14], fill=tuple(int(c) for c in colour))
        draw.text((x + 18, y), text, fill=TEXT, font=font)
        x += step
    return out


def save_png(image: Image.Image, path: str | os.PathLike) -> Path:
    """Write ``image`` as PNG atomically (a reader never sees half a file)."""
    buf = io.BytesIO()
    image.save(buf, format="PNG")
    return write_atomic(path, lambda fh: fh.write(buf.getvalue()))
