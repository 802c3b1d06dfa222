"""The Reachability panel draws the arm from simple shapes when the URDF's meshes are missing or ViserUrdf fails."""

from pathlib import Path

import numpy as np
import pytest
import viser

from app.ik.reachability import Reach
from app.ik.robot import load_robot
from app.clouds.scene_sources import open_source
from app.viewer.panels.reach_panel import BASE_NODE, ReachPanel, ShapeArm
from app.viewer.session import ViewerSession

REPO = Path(__file__).resolve().parents[3]
LIMIT = '<limit lower="-2" upper="2" effort="10" velocity="2"/>'
MESHLESS = f"""<robot name="arm">
  <link name="base"><visual><geometry><mesh filename="meshes/base.stl"/></geometry></visual></link>
  <link name="l1"><visual><geometry><mesh filename="meshes/l1.stl"/></geometry></visual></link>
  <link name="l2"/>
  <link name="tool"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><origin xyz="0 0 0.3"/><axis xyz="0 0 1"/>{LIMIT}</joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0 0 0.2"/><axis xyz="0 1 0"/>{LIMIT}</joint>
  <joint name="j3" type="fixed"><parent link="l2"/><child link="tool"/><origin xyz="0 0 0.4"/></joint>
</robot>
"""


@pytest.fixture
def server():
    srv = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    yield srv
    srv.stop()


def _panel(server, robot) -> ReachPanel:
    return ReachPanel(ViewerSession(server, open_source(REPO / "scenes"), None), robot)


def _shape_nodes(server) -> list[str]:
    return sorted(n for n in server.scene._handle_from_node_name if n.startswith(f"{BASE_NODE}/arm/"))


def test_a_meshless_urdf_gives_the_notice_and_an_arm_of_shapes_that_animates(server, tmp_path):
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(MESHLESS)
    robot = load_robot(urdf, "tool")
    panel = _panel(server, robot)
    assert panel.notice.content == f"**Note:** {robot.notice}" and "2 mesh files of arm.urdf are missing" in robot.notice
    assert panel._arm is None and _shape_nodes(server) == []  # nothing drawn until reachability is on
    panel.enabled.value = True
    assert isinstance(panel._arm, ShapeArm)
    assert _shape_nodes(server) == [f"{BASE_NODE}/arm/{kind}_{i}" for kind in ("joint", "link") for i in range(3)]
    bones = robot.bones(robot.home)
    for bone, link in zip(bones, panel._arm.links):
        assert np.allclose(link.position, bone.mean(0)) and np.isclose(link.height, np.linalg.norm(bone[1] - bone[0]))
    q = np.array([0.4, 1.2])
    panel.answers = [Reach(True, 0.0, 0.0, list(q), [0.0, 0.0], 10.0, 5)]
    panel.grasp_selected(0)
    panel._animation.join(10)
    tip = robot.bones(q)[-1]
    last = panel._arm.links[-1]
    assert np.allclose(last.position, tip.mean(0)) and np.allclose(panel._arm.joints[-1].position, tip[1])
    z = viser.transforms.SO3(np.asarray(last.wxyz)).as_matrix()[:, 2]
    assert np.allclose(z, (tip[1] - tip[0]) / np.linalg.norm(tip[1] - tip[0]))  # the cylinder's axis lies along its bone
    panel.show_robot.value = False
    assert panel._arm is None and _shape_nodes(server) == []


def test_when_viser_cannot_load_the_urdf_the_arm_is_drawn_from_shapes_with_the_reason(server, monkeypatch):
    import viser.extras

    calls = []

    def refuse(*_args, **_kwargs):
        calls.append(1)
        raise ValueError("unsupported geometry\nsecond line")

    monkeypatch.setattr(viser.extras, "ViserUrdf", refuse)
    panel = _panel(server, load_robot())
    assert panel.notice.content == ""
    panel.enabled.value = True
    assert isinstance(panel._arm, ShapeArm) and len(panel._arm.links) == 8
    assert panel.notice.content == ("**Arm drawn from simple shapes:** the URDF viewer could not load iiwa14.urdf "
                                    "(ValueError: unsupported geometry)")
    panel.show_robot.value = False
    panel.show_robot.value = True
    assert isinstance(panel._arm, ShapeArm) and len(calls) == 1  # not retried on every toggle


def test_the_shipped_iiwa_is_still_drawn_by_viser_urdf(server):
    panel = _panel(server, load_robot())
    panel.enabled.value = True
    assert not isinstance(panel._arm, ShapeArm) and panel._arm is not None and panel.notice.content == ""
