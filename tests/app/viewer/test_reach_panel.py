"""The viewer's Reachability panel in-process: colours by reachability, the arm at a selected grasp, base pose I/O."""

from pathlib import Path

import numpy as np
import pytest
import viser

from app.ik.base_pose import DEFAULT_T_BASE_CAMERA
from app.ik.robot import load_robot
from app.clouds.scene_sources import open_source
from app.viewer.panels.reach_panel import REACHABLE, UNREACHABLE
from app.viewer.result import DetectSettings
from app.viewer.session import ViewerSession
from app.viewer.tab import ViewerTab
from model.sampling.detector import Detector

REPO = Path(__file__).resolve().parents[3]


@pytest.fixture
def tab(ckpt):
    srv = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    s = ViewerTab(ViewerSession(srv, open_source(REPO / "scenes"), Detector.from_checkpoint(ckpt, device="cpu")), robot=load_robot())
    yield s
    srv.stop()


def test_reachability_colours_and_selected_arm(tab):
    panel = tab.reach
    assert tab.session.detect(DetectSettings(prompt=tab.session.scene.prompts[0], n=8, steps=5))
    result = tab.session.wait()
    panel.enabled.value = True
    panel.wait()
    assert panel.answers is not None and len(panel.answers) == 8
    colours = tab.results.detected.handle.batched_colors
    expected = [REACHABLE if a.reachable else UNREACHABLE for a in panel.answers]
    assert np.array_equal(colours, np.array(expected, np.uint8))
    assert "reachable" in panel.summary.content and "ms per grasp" in panel.summary.content
    tab.session.pick(int(result.order[0]))
    assert "iiwa_joint_1" in panel.joints.content and "margin" in panel.joints.content
    panel.enabled.value = False
    labels = [result.checks.label(i) for i in range(8)]
    from app.viewer import glyphs

    assert np.array_equal(tab.results.detected.handle.batched_colors, glyphs.colours(labels))


def test_base_pose_fields_save_and_load(tab, tmp_path):
    panel = tab.reach
    panel.cam_position.value = (1.0, 0.1, 0.7)
    panel.set_base_from_fields()
    assert np.allclose(panel.T_base_camera[:3, 3], [1.0, 0.1, 0.7])
    gizmo_T = np.linalg.inv(panel.T_base_camera)
    assert np.allclose(panel.gizmo.position, gizmo_T[:3, 3])
    panel.file.value = str(tmp_path / "base.json")
    assert panel.save() is not None
    panel._set_base(DEFAULT_T_BASE_CAMERA)
    assert panel.load() and np.allclose(panel.T_base_camera[:3, 3], [1.0, 0.1, 0.7])
    panel.file.value = str(tmp_path / "missing.json")
    assert not panel.load() and "Not loaded" in panel.summary.content
