"""The shipped iiwa 14 URDF against its published kinematics."""

import numpy as np
import pytest

from app.ik.robot import IIWA14_HOME, load_robot
from model.errors import InputError


@pytest.fixture(scope="module")
def iiwa():
    return load_robot()


def test_zero_configuration_stands_straight_up_1306_mm(iiwa):
    T = iiwa.fk(np.zeros(7))
    assert np.allclose(T[:3, 3], [0, 0, 0.36 + 0.42 + 0.40 + 0.126], atol=1e-9)
    assert np.allclose(T[:3, :3], np.eye(3), atol=1e-9)


@pytest.mark.parametrize(
    "q, position",
    [
        ([0, np.pi / 2, 0, 0, 0, 0, 0], [0.42 + 0.40 + 0.126, 0, 0.36]),  # shoulder at 90°: arm horizontal along +x
        ([np.pi / 2, np.pi / 2, 0, 0, 0, 0, 0], [0, 0.946, 0.36]),  # and turned by the base joint
        ([0, 0, 0, np.pi / 2, 0, 0, 0], [0.40 + 0.126, 0, 0.78]),  # elbow at 90°: forearm horizontal at 0.78 m
        ([0, 0, 0, 0, 0, np.pi / 2, 0], [0.126, 0, 1.18]),  # wrist at 90°
    ],
)
def test_known_configurations(iiwa, q, position):
    assert np.allclose(iiwa.fk(np.array(q, float))[:3, 3], position, atol=1e-9)


def test_joint_limits_and_skeleton(iiwa):
    deg = np.degrees(iiwa.upper)
    assert np.allclose(deg, [170, 120, 170, 120, 170, 120, 175])
    assert np.allclose(iiwa.lower, -iiwa.upper)
    vel = np.degrees(np.asarray(iiwa.model.velocityLimit))
    assert np.allclose(vel, [85, 85, 100, 75, 130, 135, 135])
    assert np.allclose(iiwa.link_origins(np.zeros(7))[:, 2], [0, 0.1575, 0.36, 0.5645, 0.78, 0.9645, 1.18, 1.261, 1.306])
    assert np.allclose(iiwa.fk(IIWA14_HOME)[:3, 2], [0, 0, -1], atol=0.01), "home points the tool down"


def test_tool_offset_moves_the_grasp_frame_along_the_tool_axis():
    robot = load_robot(tool_offset=0.05)
    assert np.allclose(robot.fk(np.zeros(7))[:3, 3], [0, 0, 1.356])


def test_bad_robot_descriptions_are_clear(tmp_path):
    with pytest.raises(InputError, match="not found"):
        load_robot(tmp_path / "none.urdf", "tool")
    with pytest.raises(InputError, match="no frame 'gripper'"):
        load_robot(tool_frame="gripper")
    (tmp_path / "bad.urdf").write_text("<robot")
    with pytest.raises(InputError, match="not a URDF"):
        load_robot(tmp_path / "bad.urdf", "tool")
