"""``lgrasp6d serve DATASET_DIR``: the REST API and dashboard (FastAPI + uvicorn)."""

from __future__ import annotations

import argparse
from pathlib import Path

import uvicorn

from annotate.review_store import STORE_NAME, ReviewStore
from app.api.server import read_token
from app.api.service import DEFAULT_MAX_UPLOAD, ServiceState, create_app
from app.commands.sample import DEFAULT_CHECKPOINT, resolve_checkpoint
from app.ik.base_pose import DEFAULT_T_BASE_CAMERA, load_base_pose
from app.ik.robot import load_robot
from app.scene_sources import open_source
from model.detector import Detector
from model.errors import LGrasp6DError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("data", help="a Grasp-Anything-6D folder, a folder of point clouds, or of RGB-D frames")
    parser.add_argument("--checkpoint", help=f"model checkpoint (default {DEFAULT_CHECKPOINT} when present)")
    parser.add_argument("--host", default="127.0.0.1", help="interface (default 127.0.0.1; anything else needs --token-file)")
    parser.add_argument("--port", type=int, default=8000)
    parser.add_argument("--token-file", help="file holding the bearer token clients must send")
    parser.add_argument("--store", help="review store (default DATA/review.sqlite when it exists)")
    parser.add_argument("--base-pose", help='JSON {"T_base_camera": 4x4} for poses in the robot base frame and /reach')
    parser.add_argument("--max-upload-mb", type=float, default=DEFAULT_MAX_UPLOAD / 2**20, help="largest upload (default 50 MB)")
    parser.add_argument("--queue", type=int, default=8, help="requests that may wait for the model before a 503 (default 8)")
    parser.add_argument("--device", choices=("cpu", "cuda"))


def build_state(args: argparse.Namespace, viewer_url: str | None = None) -> ServiceState:
    """The service's state from command-line arguments (shared with the viewer's --api-port)."""
    source = open_source(args.data)
    try:
        detector, why = Detector.from_checkpoint(resolve_checkpoint(args.checkpoint), device=args.device), None
    except LGrasp6DError as exc:
        if args.checkpoint:
            raise
        detector, why = None, str(exc)
    store_path = Path(args.store) if getattr(args, "store", None) else Path(args.data) / STORE_NAME
    store = ReviewStore(store_path) if getattr(args, "store", None) or store_path.is_file() else None
    T = load_base_pose(args.base_pose) if getattr(args, "base_pose", None) else DEFAULT_T_BASE_CAMERA
    return ServiceState(
        source, detector, why, store, load_robot(), T,
        max_upload=int(getattr(args, "max_upload_mb", DEFAULT_MAX_UPLOAD / 2**20) * 2**20),
        queue_size=getattr(args, "queue", 8), viewer_url=viewer_url,
    )


def run(args: argparse.Namespace) -> int:
    token = read_token(args.token_file, args.host)
    state = build_state(args)
    state.token = token
    if state.detector is None:
        print(f"warning: no model, detection is off ({state.detector_error})")
    print(f"LGrasp6D API on http://{args.host}:{args.port} (docs at /docs, dashboard at /)", flush=True)
    uvicorn.run(create_app(state), host=args.host, port=args.port, log_level="warning")
    return 0
