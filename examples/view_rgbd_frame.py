"""Open the viewer on your own RGB-D frame: a colour image, a depth image and the camera intrinsics.

    python examples/view_rgbd_frame.py --rgb color.png --depth depth.png --intrinsics camera.json
    python examples/view_rgbd_frame.py --rgb color.jpg --depth depth.png --fx 615.2 --fy 615.4 --cx 320.1 --cy 240.7

Open the printed URL, type a prompt ("grasp the blue mug") and the grippers land on your scene.
Depth holds raw sensor units, metres = raw / ``--depth-scale`` (default 1000: the millimetre PNGs of
RealSense and Azure Kinect); a ``.npy`` depth of floats in metres needs ``--depth-scale 1``. The
colour image must be registered to the depth image (same size, depth camera's intrinsics).
``--intrinsics`` is a JSON holding ``fx, fy, cx, cy`` in pixels (and optionally ``depth_scale``),
Open3D's camera JSON (``intrinsic_matrix``) or a ROS camera_info's ``K``. The frame is written the
way the viewer's RGB-D source reads it (``NAME/color.png``, ``depth.png``, ``intrinsics.json``) to
a temporary folder, or to ``--out`` to keep it: ``lgrasp6d-viewer OUT`` reopens it later. Points
outside the default workspace (x and y within 0.6 m of the optical axis, z 0.2 to 1.5 m, camera
frame) are cropped. ``--check`` opens the frame, starts the viewer, prints its URL and a one-line
summary, and exits.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import urllib.request
from pathlib import Path

import numpy as np
from PIL import Image

from app.clouds.scene_sources import open_source
from app.viewer.main import Viewer
from model.sampling.default_checkpoint import load_detector
from model.errors import LGrasp6DError


def read_camera(args: argparse.Namespace) -> dict[str, float]:
    """fx, fy, cx, cy (pixels) and depth_scale (raw units per metre) from --intrinsics or --fx/--fy/--cx/--cy."""
    scale = None
    if args.intrinsics:
        data = json.loads(Path(args.intrinsics).read_text())
        if "intrinsic_matrix" in data:  # Open3D's PinholeCameraIntrinsic JSON: 3x3, column-major
            K = np.array(data["intrinsic_matrix"], float).reshape(3, 3).T
        elif "K" in data or "k" in data:  # ROS camera_info: 3x3, row-major
            K = np.array(data.get("K", data.get("k")), float).reshape(3, 3)
        else:
            K = np.array([[data["fx"], 0, data["cx"]], [0, data["fy"], data["cy"]], [0, 0, 1]], float)
        scale = data.get("depth_scale")
    elif None in (args.fx, args.fy, args.cx, args.cy):
        raise SystemExit("view_rgbd_frame: give --intrinsics FILE.json or all of --fx --fy --cx --cy")
    else:
        K = np.array([[args.fx, 0, args.cx], [0, args.fy, args.cy], [0, 0, 1]], float)
    scale = args.depth_scale or scale or 1000.0
    return {"fx": K[0, 0], "fy": K[1, 1], "cx": K[0, 2], "cy": K[1, 2], "depth_scale": float(scale)}


def write_frame(rgb: Path, depth: Path, camera: dict[str, float], folder: Path) -> None:
    """``folder/color.png`` (8-bit RGB), ``depth.png`` (16-bit raw depth) and ``intrinsics.json``."""
    folder.mkdir(parents=True, exist_ok=True)
    with Image.open(rgb) as img:
        img.convert("RGB").save(folder / "color.png")
    if depth.suffix == ".npy":
        raw = np.load(depth)
    else:
        with Image.open(depth) as img:
            raw = np.asarray(img)
    if np.issubdtype(raw.dtype, np.floating):  # a PNG holds integers: store float depth as millimetres
        metres = np.nan_to_num(raw / camera["depth_scale"], nan=0.0, posinf=0.0, neginf=0.0)
        raw, camera = np.round(metres * 1000.0).clip(0, 65535), camera | {"depth_scale": 1000.0}
    Image.fromarray(raw.astype(np.uint16)).save(folder / "depth.png")
    (folder / "intrinsics.json").write_text(json.dumps(camera, indent=1))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rgb", required=True, help="colour image (PNG, JPEG, ...), registered to the depth image")
    ap.add_argument("--depth", required=True, help="depth image: 16-bit PNG (or TIFF) or .npy, raw sensor units")
    ap.add_argument("--intrinsics", help="JSON: fx, fy, cx, cy [, depth_scale], Open3D's intrinsic_matrix or ROS's K")
    for k in ("fx", "fy", "cx", "cy"):
        ap.add_argument(f"--{k}", type=float, help=f"{k} in pixels (instead of --intrinsics)")
    ap.add_argument("--depth-scale", type=float, help="raw depth units per metre (default: the JSON's depth_scale, else 1000)")
    ap.add_argument("--name", help="the scene's name in the viewer (default: the colour image's file name)")
    ap.add_argument("--out", help="keep the laid-out frame in this folder (default: a temporary one)")
    ap.add_argument("--checkpoint", help="default: the shipped checkpoint")
    ap.add_argument("--device", choices=("cpu", "cuda"), help="default: cuda when available, else cpu")
    ap.add_argument("--host", default="127.0.0.1", help="interface to listen on (default 127.0.0.1: this machine only)")
    ap.add_argument("--port", type=int, default=8080, help="port (default 8080; 0: any free port)")
    ap.add_argument("--check", action="store_true", help="open the frame, start the viewer, print a summary and exit")
    args = ap.parse_args()

    try:
        camera = read_camera(args)
    except (OSError, ValueError, KeyError, TypeError) as exc:  # unreadable file, missing key, not a 3x3 matrix
        raise SystemExit(f"view_rgbd_frame: {args.intrinsics}: not usable intrinsics ({exc!r})") from None
    name = args.name or Path(args.rgb).stem
    with tempfile.TemporaryDirectory(prefix="rgbd-frame-") as tmp:
        root = Path(args.out) if args.out else Path(tmp)
        try:
            write_frame(Path(args.rgb), Path(args.depth), camera, root / name)
            source = open_source(root)
            scene = source.load(name)  # what a tab shows: back-projected, cropped to the workspace, 8192 points
            detector, why = load_detector(args.checkpoint, args.device)
        except (LGrasp6DError, OSError, ValueError) as exc:  # OSError: a missing or unreadable image
            print(f"view_rgbd_frame: error: {exc}", file=sys.stderr)
            return 2
        if detector is None:
            print(f"view_rgbd_frame: warning: no model, browsing only ({why})", file=sys.stderr)
        z = scene.points[:, 2]
        summary = (f"scene {name!r} opened: {len(scene.points)} points from {scene.raw_points} depth pixels, "
                   f"z {z.min():.2f}..{z.max():.2f} m; model {'loaded' if detector else 'missing'}")
        viewer = Viewer(source, detector, host=args.host, port=args.port, detector_error=why)
        try:
            print(f"LGrasp6D viewer: open {viewer.url()} in a browser (Ctrl+C stops it)", flush=True)
            if args.check:
                with urllib.request.urlopen(viewer.url(), timeout=30) as r:
                    print(f"check: {summary}; viewer answers HTTP {r.status}", flush=True)
                return 0
            print(summary, flush=True)
            viewer.server.sleep_forever()
        except KeyboardInterrupt:
            pass
        finally:
            viewer.stop()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
