"""The arm: a Pinocchio model from a URDF, its tool frame, and forward kinematics.

The shipped model is the KUKA LBR iiwa 14 R820 (``iiwa14.urdf`` beside this file) with the tool
frame at the flange: the grasp frame of DESIGN.md (origin at the gripper's mounting face, fingers
along +z) *is* the flange frame, shifted by ``tool_offset`` metres along +z when an adapter sits
between them. Users load their own robot with ``urdf`` and ``tool_frame``.

A user's URDF is checked in Python first (:mod:`app.ik.urdf_check`: one line naming the line and
element of the first problem); Pinocchio's C++ parser then runs with the process's stderr routed
to a temporary file, so its log lines never reach the user and its most specific one goes into our
message when it still refuses the file. Mesh files are not needed for reachability: a URDF whose
meshes are missing loads, and :attr:`Robot.notice` says so.
"""

from __future__ import annotations

import os
import sys
import tempfile
import threading
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from app.ik.urdf_check import check_urdf, missing_meshes, printable
from model.errors import InputError

IIWA14_URDF = Path(__file__).with_name("iiwa14.urdf")
IIWA14_TOOL = "flange"
IIWA14_HOME = np.array([0.0, 0.5, 0.0, 1.5, 0.0, 1.14, 0.0])  # tool pointing down, 0.57 m in front, 0.44 m up
_GENERIC = ("joint xml is not initialized correctly", "does not contain a valid URDF model")
_STDERR_LOCK = threading.Lock()  # file descriptor 2 is process-wide: one redirected call at a time


@dataclass
class Robot:
    """A serial arm: model, tool frame, nominal configuration, the tool offset along the tool's +z, mesh files not found."""

    model: pin.Model
    tool_frame: str
    urdf: Path
    home: np.ndarray
    tool_offset: float = 0.0
    missing_meshes: tuple[str, ...] = ()
    frame_id: int = field(init=False)

    def __post_init__(self) -> None:
        if not self.model.existFrame(self.tool_frame):
            names = ", ".join(printable(f.name) for f in self.model.frames if f.name != "universe")
            raise InputError(f"{self.urdf}: no frame {self.tool_frame!r} (frames: {printable(names, 400)})")
        self.frame_id = self._frame_id(self.tool_frame)
        self.home = np.asarray(self.home, float)
        if self.home.shape != (self.model.nq,):
            raise InputError(f"the nominal configuration has {self.home.size} values; the robot has {self.model.nq} joints")
        self.home = np.clip(self.home, self.model.lowerPositionLimit, self.model.upperPositionLimit)

    def _frame_id(self, name: str) -> int:
        """The frame called ``name``; the link's when a joint has the same name (legal in URDF; getFrameId raises then)."""
        ids = [i for i, frame in enumerate(self.model.frames) if frame.name == name]
        links = [i for i in ids if self.model.frames[i].type == pin.FrameType.BODY]
        return (links or ids)[0]

    @property
    def notice(self) -> str | None:
        """One line for the user when mesh files are missing (the kinematics still work), else None."""
        n = len(self.missing_meshes)
        if not n:
            return None
        files, are = ("mesh file", "is") if n == 1 else ("mesh files", "are")
        return (f"{n} {files} of {self.urdf.name} {are} missing (first: {printable(self.missing_meshes[0], 120)}); "
                "reachability uses the kinematics only")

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

    def bones(self, q: np.ndarray) -> np.ndarray:
        """``(J + 1, 2, 3)`` segments parent joint origin -> joint origin, then last joint -> tool, in the base frame.

        The arm drawn from simple shapes when its meshes cannot be shown; following the parent of
        each joint keeps a branched robot's segments on its links.
        """
        data = self.model.createData()
        pin.framesForwardKinematics(self.model, data, np.asarray(q, float))
        origin = [data.oMi[j].translation.copy() for j in range(self.model.njoints)]  # 0: the universe, at the base
        segments = [(origin[self.model.parents[j]], origin[j]) for j in range(1, self.model.njoints)]
        segments.append((origin[self.model.frames[self.frame_id].parentJoint], data.oMf[self.frame_id].translation.copy()))
        return np.array(segments, float).reshape(-1, 2, 3)


def _parser_reason(log: str) -> str | None:
    """urdfdom's first two specific log lines ("Error:   ...": the problem, then usually the element), as one line."""
    lines = [line.strip() for line in log.splitlines()]
    errors = [line.split(":", 1)[1].strip() for line in lines if line.startswith(("Error:", "Warning:"))]
    errors = [e for e in dict.fromkeys(errors) if e and not any(g in e for g in _GENERIC)]
    if not errors:
        others = [line for line in lines if line and not line.startswith("at line")]
        return printable(others[0], 300) if others else None
    return printable("; ".join(errors[:2]), 300)


def _build_model(path: Path) -> pin.Model:
    """``pin.buildModelFromUrdf`` with file descriptor 2 on a temporary file; one-line InputError if it refuses."""
    with _STDERR_LOCK, tempfile.TemporaryFile() as log:
        sys.stderr.flush()
        saved = os.dup(2)
        os.dup2(log.fileno(), 2)
        try:
            model, error = pin.buildModelFromUrdf(str(path)), None
        except (RuntimeError, ValueError) as exc:
            model, error = None, exc
        finally:
            sys.stderr.flush()
            os.dup2(saved, 2)
            os.close(saved)
        if error is None:
            return model
        log.seek(0)
        reason = _parser_reason(log.read().decode("utf-8", "replace")) or str(error).strip() or type(error).__name__
    raise InputError(f"{path}: Pinocchio's URDF parser refused it: {reason}")


def load_robot(urdf: str | os.PathLike | None = None, tool_frame: str | None = None, tool_offset: float = 0.0,
               home: np.ndarray | None = None) -> Robot:
    """The shipped iiwa 14 (no ``urdf``), or the user's URDF with its ``tool_frame``; revolute/prismatic joints only."""
    path = Path(urdf) if urdf else IIWA14_URDF
    if not path.is_file():
        raise InputError(f"robot URDF {path} not found")
    summary = check_urdf(path)
    model = _build_model(path)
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
    return Robot(model, tool, path, np.asarray(nominal, float), float(tool_offset), missing_meshes(summary.meshes, path))
