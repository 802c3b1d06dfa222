"""``lgrasp6d reach``: can the KUKA iiwa (or your arm) reach these grasps? IK with pink per grasp."""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from app.ik.base_pose import DEFAULT_T_BASE_CAMERA, load_base_pose
from app.ik.reachability import reachability
from app.ik.robot import load_robot
from model.errors import InputError
from model.io.npy import loads_npy


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--grasps", required=True, help="grasps in the camera frame: a `lgrasp6d sample --out` .npz (poses N x 4 x 4)")
    parser.add_argument("--base-pose", help='JSON {"T_base_camera": 4x4}: the camera in the robot base frame (default: base beside the table)')
    parser.add_argument("--robot-urdf", help="your robot's URDF instead of the shipped KUKA LBR iiwa 14")
    parser.add_argument("--tool-frame", help="the URDF frame the grasp frame is attached to (default flange for the iiwa)")
    parser.add_argument("--tool-offset", type=float, default=0.0, help="adapter length from tool frame to the grasp frame along +z, metres (default 0)")
    parser.add_argument("--scene-points", help="scene points (.npy, camera frame) to also check the arm's links against")
    parser.add_argument("--json", action="store_true", help='print {"grasps": [...]}')


def _poses(path: str) -> np.ndarray:
    try:
        with np.load(path, allow_pickle=False) as npz:
            if "poses" not in npz:
                raise InputError(f"{path}: no 'poses' array (expected the output of `lgrasp6d sample --out`)")
            return np.asarray(npz["poses"], float)
    except FileNotFoundError:
        raise InputError(f"{path} not found") from None
    except (OSError, ValueError) as exc:
        raise InputError(f"{path}: not a readable .npz ({exc})") from None


def run(args: argparse.Namespace) -> int:
    poses = _poses(args.grasps)
    T = load_base_pose(args.base_pose) if args.base_pose else DEFAULT_T_BASE_CAMERA
    robot = load_robot(args.robot_urdf, args.tool_frame, args.tool_offset)
    if robot.notice:
        print(f"lgrasp6d reach: note: {robot.notice}", file=sys.stderr)
    points = None
    if args.scene_points:
        with open(args.scene_points, "rb") as fh:
            points = loads_npy(fh.read(), args.scene_points)
    start = time.perf_counter()
    answers = reachability(robot, T, poses, points=points)
    seconds = time.perf_counter() - start
    if args.json:
        print(json.dumps({"grasps": [a.to_dict() for a in answers], "seconds": seconds}))
        return 0
    for i, a in enumerate(answers):
        extra = "" if a.scene_collision is None else (" · arm hits scene" if a.scene_collision else " · arm clear")
        print(f"{i:4d} {'reachable  ' if a.reachable else 'unreachable'} {a.position_error_m * 1000:7.2f} mm "
              f"{a.orientation_error_deg:6.2f} deg  q = [{', '.join(f'{v:+.3f}' for v in a.q)}]{extra}")
    n = sum(a.reachable for a in answers)
    print(f"{n} of {len(answers)} reachable ({seconds * 1000 / max(len(answers), 1):.1f} ms per grasp)")
    return 0
