"""Detect grasps in your own point cloud and print the best ones in the robot base frame.

    python examples/detect_cloud.py CLOUD.ply "grasp the blue mug" [--base-pose base.json] [--top 5]

CLOUD is a ``.ply`` / ``.pcd`` (read by Open3D) or ``.npy`` ``(N, 3|6)`` file in metres, in the
camera frame (x right, y down, z forward). It is cropped to the default workspace and resampled to
the model's 8192 points. ``--base-pose`` is a JSON ``{"T_base_camera": 4x4}``; without it the
viewer's default camera mounting is used.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from app.ik.base_pose import DEFAULT_T_BASE_CAMERA, load_base_pose
from app.clouds.scene_sources import CloudFolderSource
from model.sampling.default_checkpoint import resolve_checkpoint
from model.sampling.detector import Detector
from model.errors import LGrasp6DError
from model.sampling.pipeline import Pipeline
from model.sampling.plan import DetectRequest


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("cloud", help=".ply, .pcd or .npy point cloud (metres, camera frame)")
    ap.add_argument("prompt", help="what to grasp, e.g. 'grasp the blue mug'")
    ap.add_argument("--base-pose", help='JSON {"T_base_camera": 4x4}: the camera in the robot base frame')
    ap.add_argument("--checkpoint", help="default: the shipped checkpoint")
    ap.add_argument("--top", type=int, default=5, help="how many grasps to print (default 5)")
    ap.add_argument("--json", action="store_true", help="print the top grasps as JSON")
    args = ap.parse_args()

    cloud = Path(args.cloud)
    try:  # a bad file, base pose or checkpoint is one line on stderr, not a traceback
        scene = CloudFolderSource(cloud.parent).load(cloud.stem)  # crop to the workspace, resample to 8192 points
        T_base_camera = load_base_pose(args.base_pose) if args.base_pose else DEFAULT_T_BASE_CAMERA
        pipeline = Pipeline(Detector.from_checkpoint(resolve_checkpoint(args.checkpoint), device="cpu"))
        out = pipeline.run(scene.points, DetectRequest(args.prompt))
    except LGrasp6DError as exc:
        print(f"detect_cloud.py: error: {exc}", file=sys.stderr)
        return 2

    best = []
    for g in out.grasps()[: args.top]:
        pose_base = T_base_camera @ np.array(g["pose"])
        best.append({"rank": g["rank"], "passed": g["passed"], "reason": g["reason"], "score": round(g["score"], 3),
                     "width_m": round(g["width"], 4), "position_base_m": np.round(pose_base[:3, 3], 4).tolist(),
                     "approach_base": np.round(pose_base[:3, 2], 3).tolist(), "pose_base": pose_base.tolist()})
    if args.json:
        print(json.dumps({"prompt": args.prompt, "passed": out.passed, "delivered": len(out.widths), "grasps": best,
                          "grounding": None if out.grounding is None else out.grounding.to_json()}))
        return 0
    if out.grounding is not None:  # which object the grasps are for, or that nothing in the cloud matches the prompt
        print(out.grounding.readout(args.prompt))
    print(f"{out.passed} of {len(out.widths)} delivered grasps pass the checks ({out.timings['total']:.2f} s); best first, robot base frame:")
    for g in best:
        print(f"  #{g['rank']}  {g['reason']:<28} score {g['score']:.2f}  width {g['width_m'] * 1000:.0f} mm  "
              f"at {g['position_base_m']}  approach {g['approach_base']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
