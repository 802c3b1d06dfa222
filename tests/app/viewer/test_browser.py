"""A real browser: headless Debian chromium renders the viewer before and after a detection, and a
prompt typed into its Prompt box detects and exports as a user does it.

Driven over the Chrome DevTools Protocol; nothing is downloaded (the viser client ships in its
wheel). Screenshots go to pytest's temp folder, or to ``$LGRASP6D_SCREENSHOTS`` when set.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import numpy as np
from PIL import Image

from app.clouds.scene_sources import open_source
from app.viewer.main import Viewer
from app.viewer.result import DetectSettings
from model.sampling.detector import Detector

REPO = Path(__file__).resolve().parents[3]


def _canvas(img: np.ndarray) -> np.ndarray:
    """The 3D view: left of the docked control panel, below the software-rendering notice."""
    return img[170:, : int(img.shape[1] * 0.6)].astype(np.int16)


def _changed(a: np.ndarray, b: np.ndarray) -> float:
    """Fraction of the 3D view's pixels that differ between two screenshots."""
    return float((np.abs(_canvas(a) - _canvas(b)).sum(-1) > 30).mean())


def _not_blank(img: np.ndarray) -> bool:
    canvas = _canvas(img)
    return canvas.std() > 10 and len(np.unique(canvas.reshape(-1, 3), axis=0)) > 200


def _settled(devtools, condition, timeout: float, what: str) -> np.ndarray:
    """Screenshots until two in a row meet ``condition`` and show the same view (drawing done); the last one.

    Software WebGL takes seconds to draw a cloud: this waits as long as that takes, and no longer.
    """
    deadline = time.monotonic() + timeout
    previous = None
    while True:
        shot = devtools.screenshot()
        if condition(shot) and previous is not None and condition(previous) and _changed(shot, previous) < 0.0005:
            return shot
        if time.monotonic() > deadline:
            raise TimeoutError(f"timed out after {timeout:.0f} s waiting for {what}")
        previous = shot
        time.sleep(0.3)


def test_chromium_renders_the_scene_and_the_detected_grippers(ckpt, tmp_path, chromium):
    out = Path(os.environ.get("LGRASP6D_SCREENSHOTS", tmp_path))
    out.mkdir(parents=True, exist_ok=True)
    viewer = Viewer(open_source(REPO / "scenes"), Detector.from_checkpoint(ckpt, device="cpu"), port=0)
    devtools = None
    try:
        devtools = chromium()
        devtools.call("Page.enable")
        devtools.call("Page.navigate", url=viewer.url())
        devtools.wait_until(lambda: any(s.scene is not None for s in list(viewer.sessions.values())), 90, "the viewer to open a scene")
        session = next(iter(viewer.sessions.values()))
        try:
            before = _settled(devtools, _not_blank, 90, "the point cloud to be drawn")
        finally:
            Image.fromarray(devtools.screenshot()).save(out / "viewer-scene.png")

        assert session.detect(DetectSettings(prompt=session.scene.prompts[0], n=64, steps=10))
        assert session.wait(120) is not None
        try:
            _settled(devtools, lambda shot: _changed(shot, before) > 0.002, 60, "the detected grippers to be drawn")
        finally:
            after = devtools.screenshot()
            Image.fromarray(after).save(out / "viewer-detected.png")
    finally:
        viewer.stop()


def test_a_prompt_typed_in_chromium_detects_and_export_downloads_the_ranked_list(ckpt, tmp_path, chromium):
    downloads = tmp_path / "downloads"
    downloads.mkdir()
    viewer = Viewer(open_source(REPO / "scenes"), Detector.from_checkpoint(ckpt, device="cpu"), port=0)
    try:
        devtools = chromium()
        devtools.call("Page.enable")
        devtools.call("Page.setDownloadBehavior", behavior="allow", downloadPath=str(downloads))  # this page's downloads
        devtools.call("Page.navigate", url=viewer.url())
        devtools.wait_until(lambda: any(s.scene is not None for s in list(viewer.sessions.values())), 90, "the viewer to open a scene")
        session = next(iter(viewer.sessions.values()))
        prompt = session.scene.prompts[1]
        devtools.wait_until(lambda: devtools.focus_text_box_before("Detect"), 60, "the prompt box")  # the Prompt panel's first widget
        devtools.call("Input.insertText", text=prompt)  # as typed: the box's value changes in the page, viser sends it
        for kind in ("keyDown", "keyUp"):
            devtools.call("Input.dispatchKeyEvent", type=kind, key="Enter", code="Enter", windowsVirtualKeyCode=13)
        devtools.wait_until(lambda: session.result is not None and session.result.settings.prompt == prompt, 120,
                            "the typed prompt's detection")
        sent = []
        real = session.download
        session.download = lambda name, data: (sent.append(name), real(name, data))
        export = "[...document.querySelectorAll('button')].find(b => b.textContent.trim() === 'Export JSON')"
        devtools.wait_until(lambda: devtools.evaluate(f"{export}.disabled") is False, 30, "Export JSON to be enabled")
        devtools.evaluate(f"{export}.click()")
        devtools.wait_until(lambda: sent, 30, "the click to reach the viewer")
        name = f"{session.scene.id}-grasps.json"
        devtools.wait_until(lambda: (downloads / name).is_file(), 60, "the exported file")
        payload = json.loads((downloads / name).read_text())
        assert payload["settings"]["prompt"] == prompt and payload["scene"] == session.scene.id
        assert [g["rank"] for g in payload["grasps"]] == list(range(1, len(session.result.delivery.widths) + 1))
    finally:
        viewer.stop()
