"""``lgrasp6d serve DATASET_DIR``: the REST API and dashboard (FastAPI + uvicorn)."""

from __future__ import annotations

import argparse

import uvicorn

from annotate.review.ga6d_import import review_store_for
from annotate.review.review_store import open_store
from app.api.server import read_token
from app.api.service import DEFAULT_MAX_UPLOAD, ServiceState, create_app
from model.sampling.default_checkpoint import DEFAULT_CHECKPOINT, load_detector
from model.sampling.pipeline import warm_up
from app.ik.base_pose import DEFAULT_T_BASE_CAMERA, load_base_pose
from app.ik.robot import load_robot
from app.clouds.scene_sources import open_source


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("data", help="a Grasp-Anything-6D folder, a folder of point clouds, or of RGB-D frames")
    parser.add_argument("--checkpoint", help=f"model checkpoint (default {DEFAULT_CHECKPOINT} when present)")
    parser.add_argument("--host", default="127.0.0.1", help="interface (default 127.0.0.1; anything else needs --token-file)")
    parser.add_argument("--port", type=int, default=8000)
    parser.add_argument("--token-file", help="file holding the bearer token clients must send")
    parser.add_argument("--store", help="review store (default DATA/review.sqlite when it exists)")
    parser.add_argument("--review", action="store_true",
                        help="serve the review queue of a Grasp-Anything-6D folder's own grasps (their store is made on first use)")
    parser.add_argument("--base-pose", help='JSON {"T_base_camera": 4x4} for poses in the robot base frame and /reach')
    parser.add_argument("--max-upload-mb", type=float, default=DEFAULT_MAX_UPLOAD / 2**20, help="largest upload (default 50 MB)")
    parser.add_argument("--queue", type=int, default=8, help="requests that may wait for the model before a 503 (default 8)")
    parser.add_argument("--device", choices=("cpu", "cuda"))


def build_state(args: argparse.Namespace) -> ServiceState:
    """The service's state from the command line (the viewer builds its own from what it already loaded)."""
    source = open_source(args.data)
    detector, why = load_detector(args.checkpoint, args.device)
    T = load_base_pose(args.base_pose) if args.base_pose else DEFAULT_T_BASE_CAMERA
    return ServiceState(
        source, detector, why, review_store_for(args.data, args.store) if args.review else open_store(args.data, args.store),
        load_robot(), T,
        max_upload=int(args.max_upload_mb * 2**20), queue_size=args.queue,
    )


def run(args: argparse.Namespace) -> int:
    token = read_token(args.token_file, args.host)
    state = build_state(args)
    state.token = token
    if state.detector is None:
        print(f"warning: no model, detection is off ({state.detector_error})")
    else:  # the first detection in a process is several times slower: pay for it before the first client
        print(f"model warmed up in {warm_up(state.detector):.1f} s", flush=True)
    print(f"LGrasp6D API on http://{args.host}:{args.port} (docs at /docs, dashboard at /)", flush=True)
    uvicorn.run(create_app(state), host=args.host, port=args.port, log_level="warning")
    return 0
