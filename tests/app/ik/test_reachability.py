"""Reachability with pink: reachable poses solved to tolerance, far poses refused, limits respected."""

import numpy as np
import pytest

from app.ik.base_pose import DEFAULT_T_BASE_CAMERA, check_transform, load_base_pose, save_base_pose
from app.ik.reachability import ORIENTATION_TOL_DEG, POSITION_TOL, pre_grasp, reachability
from app.ik.robot import load_robot
from model.errors import InputError

TWO_LINK = """<?xml version="1.0"?>
<robot name="planar6">
  <link name="base"/>
  {links}
  <link name="tcp"/>
  <joint name="tcp_joint" type="fixed"><parent link="l6"/><child link="tcp"/><origin xyz="0 0 0.08"/></joint>
</robot>
"""


def _six_axis_urdf() -> str:
    """A different arm: 6 joints, axes z-y-y-z-y-z, its own link lengths and limits."""
    axes = ["0 0 1", "0 1 0", "0 1 0", "0 0 1", "0 1 0", "0 0 1"]
    dz = [0.20, 0.15, 0.45, 0.40, 0.10, 0.10]
    parts = []
    parent = "base"
    for k, (axis, z) in enumerate(zip(axes, dz), 1):
        parts.append(f'<link name="l{k}"/>')
        parts.append(
            f'<joint name="j{k}" type="revolute"><parent link="{parent}"/><child link="l{k}"/>'
            f'<origin xyz="0 0 {z}"/><axis xyz="{axis}"/><limit lower="-2.8" upper="2.8" effort="10" velocity="2"/></joint>'
        )
        parent = f"l{k}"
    return TWO_LINK.format(links="\n  ".join(parts))


def _down(x, y, z):
    P = np.eye(4)
    P[:3, :3] = np.diag([1.0, -1.0, -1.0])
    P[:3, 3] = [x, y, z]
    return P


@pytest.fixture(scope="module")
def iiwa():
    return load_robot()


def test_reachable_poses_are_solved_to_tolerance_within_limits(iiwa):
    targets = np.stack([_down(0.6, 0.0, 0.3), _down(0.5, 0.3, 0.5), _down(0.45, -0.35, 0.2)])
    answers = reachability(iiwa, np.eye(4), targets)  # camera frame = base frame here
    for target, a in zip(targets, answers):
        assert a.reachable
        q = np.array(a.q)
        assert (q >= iiwa.lower).all() and (q <= iiwa.upper).all()
        T = iiwa.fk(q)
        assert np.linalg.norm(T[:3, 3] - target[:3, 3]) <= POSITION_TOL
        assert np.degrees(np.arccos(np.clip((np.trace(T[:3, :3].T @ target[:3, :3]) - 1) / 2, -1, 1))) <= ORIENTATION_TOL_DEG
        assert np.allclose(iiwa.fk(np.array(a.q_pregrasp))[:3, 3], pre_grasp(target)[:3, 3], atol=POSITION_TOL)


def test_far_poses_are_unreachable_and_still_within_limits(iiwa):
    answers = reachability(iiwa, np.eye(4), np.stack([_down(1.5, 0.0, 0.3), _down(0.0, 0.0, -0.5)]))
    for a in answers:
        assert not a.reachable and a.position_error_m > 0.05
        q = np.array(a.q)
        assert (q >= iiwa.lower - 1e-9).all() and (q <= iiwa.upper + 1e-9).all()


def test_camera_frame_grasps_go_through_the_base_pose(iiwa):
    T_cam = np.linalg.inv(DEFAULT_T_BASE_CAMERA) @ _down(0.6, 0.0, 0.3)  # the same target seen from the camera
    (a,) = reachability(iiwa, DEFAULT_T_BASE_CAMERA, T_cam[None])
    assert a.reachable
    assert np.allclose(iiwa.fk(np.array(a.q))[:3, 3], [0.6, 0, 0.3], atol=POSITION_TOL)


def test_arm_against_the_scene(iiwa):
    target = _down(0.6, 0.0, 0.3)
    wall = np.stack(np.meshgrid(np.linspace(0.2, 0.5, 40), np.linspace(-0.3, 0.3, 40), [0.55]), -1).reshape(-1, 3)
    (hit,) = reachability(iiwa, np.eye(4), target[None], points=np.c_[wall, np.zeros_like(wall)])
    far = wall + [0, 2.0, 0]
    (clear,) = reachability(iiwa, np.eye(4), target[None], points=np.c_[far, np.zeros_like(far)])
    assert hit.scene_collision is True and clear.scene_collision is False


def test_a_users_own_arm(tmp_path):
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(_six_axis_urdf())
    robot = load_robot(urdf, "tcp")
    assert robot.model.nq == 6
    reach_z = 0.20 + 0.15 + 0.45 + 0.40 + 0.10 + 0.10 + 0.08
    assert np.allclose(robot.fk(np.zeros(6))[:3, 3], [0, 0, reach_z])
    target = robot.fk(np.array([0.3, 0.6, 0.8, 0.2, 0.9, -0.4]))  # a pose the arm can take
    (a,) = reachability(robot, np.eye(4), target[None])
    assert a.reachable and len(a.q) == 6
    (b,) = reachability(robot, np.eye(4), _down(3.0, 0, 0)[None])
    assert not b.reachable
    with pytest.raises(InputError, match="--tool-frame"):
        load_robot(urdf, None)


def test_base_pose_json_round_trip_and_validation(tmp_path):
    path = save_base_pose(tmp_path / "base.json", DEFAULT_T_BASE_CAMERA)
    assert np.array_equal(load_base_pose(path), DEFAULT_T_BASE_CAMERA)
    (tmp_path / "bad.json").write_text('{"T_base_camera": [[2, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}')
    with pytest.raises(InputError, match="rigid"):
        load_base_pose(tmp_path / "bad.json")
    with pytest.raises(InputError, match="4x4"):
        check_transform([[1, 2]])
