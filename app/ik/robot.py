"""The arm: a Pinocchio model from a URDF, its tool frame, and forward kinematics.

The shipped model is the KUKA LBR iiwa 14 R820 (``iiwa14.urdf`` beside this file) with the tool
frame at the flange: the grasp frame of DESIGN.md (origin at the gripper's mounting face, fingers
along +z) *is* the flange frame, shifted by ``tool_offset`` metres along +z when an adapter sits
between them. Users load their own robot with ``urdf`` and ``tool_frame``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from model.errors import InputError

IIWA14_URDF = Path(__file__).with_name("iiwa14.urdf")
IIWA14_TOOL = "flange"
IIWA14_HOME = np.array([0.0, 0.5, 0.0, 1.5, 0.0, 1.14, 0.0])  # tool pointing down, 0.57 m in front, 0.44 m up


@dataclass
class Robot:
    """A serial arm: model, tool frame, nominal configuration and the tool offset along the tool's +z."""

    model: pin.Model
    tool_frame: str
    urdf: Path
    home: np.ndarray
    tool_offset: float = 0.0
    frame_id: int = field(init=False)

    def __post_init__(self) -> None:
        if not self.model.existFrame(self.tool_frame):
            names = ", ".join(f.name for f in self.model.frames if f.name != "universe")
            raise InputError(f"{self.urdf}: no frame {self.tool_frame!r} (frames: {names})")
        self.frame_id = self.model.getFrameId(self.tool_frame)
        self.home = np.asarray(self.home, float)
        if self.home.shape != (self.model.nq,):
            raise InputError(f"the nominal configuration has {self.home.size} values; the robot has {self.model.nq} joints")
        self.home = np.clip(self.home, self.model.lowerPositionLimit, self.model.upperPositionLimit)

    @property
    def joint_names(self) -> list[str]:
        return [n for n in self.model.names[1:]]

    @property
    def lower(self) -> np.ndarray:
        return np.asarray(self.model.lowerPositionLimit)

    @property
    def upper(self) -> np.ndarray:
        return np.asarray(self.model.upperPositionLimit)

    def tool_from_flange(self) -> np.ndarray:
        """The grasp frame in the tool frame: a shift of ``tool_offset`` along +z."""
        T = np.eye(4)
        T[2, 3] = self.tool_offset
        return T

    def fk(self, q: np.ndarray) -> np.ndarray:
        """The grasp-frame pose ``(4, 4)`` in the base frame at configuration ``q``."""
        data = self.model.createData()
        pin.framesForwardKinematics(self.model, data, np.asarray(q, float))
        return data.oMf[self.frame_id].homogeneous @ self.tool_from_flange()

    def link_origins(self, q: np.ndarray) -> np.ndarray:
        """``(J + 1, 3)`` joint origins then the tool origin, in the base frame (the arm's skeleton)."""
        data = self.model.createData()
        pin.framesForwardKinematics(self.model, data, np.asarray(q, float))
        joints = [data.oMi[j].translation.copy() for j in range(1, self.model.njoints)]
        return np.array([np.zeros(3), *joints, data.oMf[self.frame_id].translation])


def load_robot(urdf: str | os.PathLike | None = None, tool_frame: str | None = None, tool_offset: float = 0.0,
               home: np.ndarray | None = None) -> Robot:
    """The shipped iiwa 14 (no ``urdf``), or the user's URDF with its ``tool_frame``; revolute/prismatic joints only."""
    path = Path(urdf) if urdf else IIWA14_URDF
    if not path.is_file():
        raise InputError(f"robot URDF {path} not found")
    try:
        model = pin.buildModelFromUrdf(str(path))
    except (RuntimeError, ValueError) as exc:
        raise InputError(f"{path}: not a URDF Pinocchio can read ({exc})") from None
    if model.nq != model.nv:
        raise InputError(f"{path}: continuous or floating joints are not supported for reachability")
    if not np.isfinite(model.lowerPositionLimit).all() or not np.isfinite(model.upperPositionLimit).all():
        raise InputError(f"{path}: every joint needs position limits")
    if urdf is None:
        tool = tool_frame or IIWA14_TOOL
        nominal = IIWA14_HOME if home is None else home
    else:
        if not tool_frame:
            raise InputError("--robot-urdf needs --tool-frame (the frame the grasp frame is attached to)")
        tool = tool_frame
        nominal = (model.lowerPositionLimit + model.upperPositionLimit) / 2 if home is None else home
    if not np.isfinite(tool_offset):
        raise InputError("the tool offset must be a finite number of metres")
    return Robot(model, tool, path, np.asarray(nominal, float), float(tool_offset))
