"""The reachability route: can the configured arm reach these grasp poses, and how."""

from __future__ import annotations

import asyncio
from typing import Any

import numpy as np
from fastapi import APIRouter, HTTPException

from app.api.deps import State
from app.api.schemas import ReachRequest, error_responses
from app.ik.base_pose import check_transform
from app.ik.reachability import reachability
from model.errors import InputError

router = APIRouter(tags=["reach"])


@router.post("/reach", responses=error_responses(400, 401, 422, 503))
async def reach(state: State, body: ReachRequest) -> dict[str, Any]:
    """Inverse kinematics for each camera-frame pose, in the request's base pose or the served one (queued like detection)."""
    if state.robot is None:
        raise HTTPException(503, "no robot model configured")
    T = check_transform(body.T_base_camera) if body.T_base_camera is not None else state.T_base_camera
    if T is None:
        raise InputError("no base pose: send T_base_camera or start the service with --base-pose")
    if any(len(pose) != 4 or any(len(row) != 4 for row in pose) for pose in body.poses):
        raise InputError("poses must be 4x4 arrays of numbers (4 rows of 4)")  # ragged lists would be a 500 in numpy
    poses = np.asarray(body.poses, float)
    fut, _ = state.queue.submit(lambda: reachability(state.robot, T, poses))
    answers = await asyncio.wrap_future(fut)
    return {"grasps": [a.to_dict() for a in answers]}
