"""The Target panel: a click or a box in the view makes an object the target, and the readout says so; greyed grasps."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import viser

from app.clouds.scene_sources import open_source
from app.viewer import glyphs, readouts
from app.viewer.panels.target_panel import WORLD_R
from app.viewer.result import DetectSettings, score_result
from app.viewer.session import ViewerSession
from app.viewer.tab import ViewerTab
from model.grounding.ground import Grounding
from model.sampling.detector import Detector

REPO = Path(__file__).resolve().parents[3]


@pytest.fixture(scope="module")
def detector(ckpt):
    return Detector.from_checkpoint(ckpt, device="cpu")


@pytest.fixture
def tab(detector):
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    t = ViewerTab(ViewerSession(server, open_source(REPO / "scenes"), detector))
    yield t
    t.session.cancel()
    t.session.wait()
    server.stop()


def _ray_at(point_cam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A click ray in the viewer's world that passes through a point of the dataset's camera frame, from 1 m above it."""
    target = WORLD_R @ point_cam
    origin = target + np.array([0.0, 0.0, 1.0])
    return origin, target - origin


def test_a_click_on_an_object_makes_it_the_target_and_detects_without_a_prompt(tab):
    scene = tab.session.scene
    book = scene.masks[5]  # the orange book
    top = np.flatnonzero(book)[np.argmin(scene.points[book, 1])]  # its highest point (camera y is down): nothing above it
    tab.prompt.n_slider.value = 8
    tab.prompt.steps.value = 3
    tab.target.mode.value = "click"
    points = tab.target.click(*_ray_at(scene.points[top, :3]))
    assert points > 0 and tab.session.pointed is not None
    chosen = tab.session.pointed.mask
    assert (chosen & book).sum() / (chosen | book).sum() > 0.8, "the click grew to the book, not the table"
    result = tab.session.wait()
    assert result is not None and result.delivery.grounding.source == "clicked object"
    line = f"target: clicked object ({points} points)"
    assert line in tab.results.readout.content and line in tab.target.info.content
    assert not tab.target.clear_button.disabled
    tab.target.clear()
    assert tab.session.pointed is None and tab.target.clear_button.disabled


def test_a_click_that_misses_the_cloud_says_so(tab):
    tab.target.mode.value = "click"
    assert tab.target.click(np.array([0.0, 0.0, 5.0]), np.array([0.0, 0.0, 1.0])) == 0
    assert "hit no point" in tab.target.info.content and tab.session.pointed is None


def test_a_box_around_an_object_makes_it_the_target(tab):
    scene = tab.session.scene
    tab.prompt.n_slider.value = 8
    tab.prompt.steps.value = 3

    class Camera:  # the dataset camera itself, as viser reports a tab's camera (world frame)
        wxyz = np.array([np.sqrt(0.5), -np.sqrt(0.5), 0.0, 0.0])
        position = np.zeros(3)
        fov = np.radians(60.0)
        aspect = 1.0

    from annotate.labels.labels import project

    uv, _ = project(scene.points[scene.masks[3], :3] @ WORLD_R.T, np.block([[WORLD_R, np.zeros((3, 1))], [0, 0, 0, 1]]),
                    Camera.fov, 1.0)
    points = tab.target.box(uv.min(0), uv.max(0), Camera)
    assert points > 0
    chosen = tab.session.pointed.mask
    assert (chosen & scene.masks[3]).sum() >= 0.8 * scene.masks[3].sum()
    assert tab.session.pointed.source == "boxed object"


def test_nothing_matching_the_prompt_greys_the_grasps_and_says_so(tab, detector):
    scene = tab.session.scene
    settings = DetectSettings(prompt="grasp the blue mug", n=8, steps=2)
    delivery = tab.session.pipeline.run(scene.points, settings.request())
    unmatched = replace(delivery, grounding=Grounding(False, 0.12, scene.masks[0], ((0.05, 40),)))
    result = score_result(detector, scene, settings, unmatched)
    assert result.ungrounded
    np.testing.assert_array_equal(result.colours(), glyphs.greyed(glyphs.colours(result.labels())))
    green = glyphs.colours(["target"])
    assert np.abs(glyphs.greyed(green).astype(int) - 150).max() < np.abs(green.astype(int) - 150).max() / 3, "washed to grey"
    text = readouts.summary(result)
    assert "no object here matches 'grasp the blue mug' (best 0.12)" in text and "grey" in text
    found = score_result(detector, scene, settings, replace(delivery, grounding=Grounding(True, 0.9, scene.masks[0], ())))
    assert not found.ungrounded and np.array_equal(found.colours(), glyphs.colours(found.labels()))


def test_one_panel_at_a_time_draws_boxes_in_the_view(detector, tmp_path):
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        t = ViewerTab(ViewerSession(server, open_source(REPO / "scenes"), detector), labels_root=tmp_path)
        t.label.select_box.value = True
        t.target.mode.value = "box"
        assert t.label.select_box.value is False, "the Target panel's box took the drag from the Label panel"
        t.label.select_box.value = True
        assert t.target.mode.value == "off", "and the Label panel's box takes it back"
        t.target.mode.value = "click"
        assert t.label.select_box.value is True, "a click target does not need the drag"
    finally:
        server.stop()
