"""The shipped iiwa 14 URDF against its published kinematics; a user's URDF: clear refusals, missing meshes."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from app.ik.robot import IIWA14_HOME, load_robot
from model.errors import InputError

REPO = Path(__file__).resolve().parents[3]
LIMIT = '<limit lower="-2" upper="2" effort="10" velocity="2"/>'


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
    with pytest.raises(InputError, match=r"bad.urdf line 1: not well-formed XML \(unclosed token, column 1\)"):
        load_robot(tmp_path / "bad.urdf", "tool")


def _two_link(joint_extra: str = "", link_extra: str = "", meshes: tuple[str, ...] = ()) -> str:
    visuals = "".join(f'<visual><geometry><mesh filename="{m}"/></geometry></visual>' for m in meshes)
    return (f'<robot name="arm">\n  <link name="base">{link_extra}{visuals}</link>\n  <link name="l1"/>\n  <link name="tool"/>\n'
            f'  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><origin xyz="0 0 0.3"/>'
            f'<axis xyz="0 1 0"/>{LIMIT}{joint_extra}</joint>\n'
            f'  <joint name="j2" type="fixed"><parent link="l1"/><child link="tool"/><origin xyz="0 0 0.4"/></joint>\n</robot>\n')


def test_pinocchios_own_refusal_is_our_one_line_and_its_log_stays_off_stderr(tmp_path, capfd):
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(_two_link(joint_extra='<dynamics damping="x"/>'))  # not a check of ours: urdfdom's parser refuses it
    with pytest.raises(InputError) as info:
        load_robot(urdf, "tool")
    text = str(info.value)
    assert text.startswith(f"{urdf}: Pinocchio's URDF parser refused it: damping value (x) is not a valid float") and "\n" not in text
    assert capfd.readouterr().err == ""


def test_urdfdom_log_lines_of_a_file_it_accepts_stay_off_stderr(tmp_path, capfd):
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(_two_link(link_extra='<inertial><mass value="heavy"/></inertial>'))  # logged by urdfdom, then ignored
    assert load_robot(urdf, "tool").model.nq == 1
    assert capfd.readouterr().err == ""


def test_a_urdf_with_missing_meshes_loads_for_kinematics_and_says_so(tmp_path):
    urdf = tmp_path / "arm.urdf"
    (tmp_path / "meshes").mkdir()
    (tmp_path / "meshes" / "here.stl").write_bytes(b"solid x")
    urdf.write_text(_two_link(meshes=("meshes/link1.stl", "meshes/here.stl", "meshes/link2.stl", "package://no_such_package_q7/l3.stl")))
    robot = load_robot(urdf, "tool")
    assert robot.missing_meshes == ("meshes/link1.stl", "meshes/link2.stl", "package://no_such_package_q7/l3.stl")
    assert robot.notice == ("3 mesh files of arm.urdf are missing (first: meshes/link1.stl); "
                            "reachability uses the kinematics only")
    assert np.allclose(robot.fk(np.zeros(1))[:3, 3], [0, 0, 0.7])
    assert load_robot().notice is None and load_robot().missing_meshes == ()


def test_bones_follow_the_joints_to_the_tool(tmp_path):
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(_two_link())
    bones = load_robot(urdf, "tool").bones(np.array([np.pi / 2]))
    assert np.allclose(bones, [[[0, 0, 0], [0, 0, 0.3]], [[0, 0, 0.3], [0.4, 0, 0.3]]])
    iiwa = load_robot()
    origins = iiwa.link_origins(np.zeros(7))
    assert np.allclose(iiwa.bones(np.zeros(7)), np.stack([origins[:-1], origins[1:]], 1))


def test_a_joint_named_like_its_link_leaves_the_tool_frame_on_the_link(tmp_path):
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(_two_link().replace('joint name="j2"', 'joint name="tool"'))  # found by fuzzing: getFrameId raised
    robot = load_robot(urdf, "tool")
    assert robot.model.frames[robot.frame_id].type == pin.FrameType.BODY
    assert np.allclose(robot.fk(np.zeros(1))[:3, 3], [0, 0, 0.7])


def _reach(tmp_path, urdf: Path) -> subprocess.CompletedProcess:
    """``python -m app.cli reach`` in a fresh process, as a user runs it: its real stderr."""
    pose = np.eye(4)
    pose[:3, 3] = [0.3, 0, 0.3]
    np.savez(tmp_path / "g.npz", poses=pose[None], widths=np.full(1, 0.05))
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    return subprocess.run([sys.executable, "-m", "app.cli", "reach", "--grasps", str(tmp_path / "g.npz"), "--robot-urdf", str(urdf),
                           "--tool-frame", "tool", "--json"], check=False, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)


@pytest.mark.parametrize(
    "joint_extra, reason",
    [
        ('<dynamics damping="x"/>', "damping value (x) is not a valid float"),  # refused by Pinocchio's parser
        ('<origin rpy="0 0"/>', 'arm.urdf line 5: <origin> of <joint name="j1">: rpy="0 0" needs 3 numbers'),  # by our check
    ],
)
def test_reach_with_a_malformed_urdf_prints_exactly_our_one_line(tmp_path, joint_extra, reason):
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(_two_link(joint_extra=joint_extra))
    run = _reach(tmp_path, urdf)
    assert run.returncode == 2
    lines = run.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("lgrasp6d reach: error: ") and reason in lines[0], run.stderr
    assert "Traceback" not in run.stderr and run.stdout == ""


def test_reach_with_a_chain_pinocchio_would_crash_on_is_refused_not_a_segfault(tmp_path):
    links = "".join(f'<link name="l{i}"/>' for i in range(5001))
    joints = "".join(f'<joint name="j{i}" type="fixed"><parent link="l{i - 1}"/><child link="l{i}"/></joint>' for i in range(1, 5001))
    urdf = tmp_path / "deep.urdf"
    urdf.write_text(f'<robot name="deep">{links}{joints}<link name="tool"/>'
                    '<joint name="jt" type="fixed"><parent link="l5000"/><child link="tool"/></joint></robot>')
    run = _reach(tmp_path, urdf)  # before the depth check: killed by SIGSEGV (returncode -11) inside Pinocchio
    assert run.returncode == 2 and run.stderr.count("\n") == 1 and "joints from the root; chains over 200" in run.stderr, run.stderr


def test_reach_with_missing_meshes_notes_it_once_and_answers(tmp_path):
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(_two_link(meshes=("meshes/link1.stl", "meshes/link2.stl", "meshes/link3.stl")))
    run = _reach(tmp_path, urdf)
    assert run.returncode == 0, run.stderr
    note = "lgrasp6d reach: note: 3 mesh files of arm.urdf are missing (first: meshes/link1.stl); reachability uses the kinematics only"
    assert run.stderr.splitlines() == [note]
    assert '"grasps"' in run.stdout
