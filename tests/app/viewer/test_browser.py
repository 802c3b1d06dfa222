"""A real browser: headless Debian chromium renders the viewer before and after a detection.

Driven over the Chrome DevTools Protocol; nothing is downloaded (the viser client ships in its
wheel). Screenshots go to pytest's temp folder, or to ``$LGRASP6D_SCREENSHOTS`` when set.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np
from PIL import Image

from app.scene_sources import open_source
from app.viewer.main import Viewer
from app.viewer.session import DetectSettings
from model.detector import Detector

REPO = Path(__file__).resolve().parents[3]


def _canvas(img: np.ndarray) -> np.ndarray:
    """The 3D view: left of the docked control panel, below the software-rendering notice."""
    return img[170:, : int(img.shape[1] * 0.6)].astype(np.int16)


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
        time.sleep(8)  # software WebGL: let the point cloud reach the screen
        before = devtools.screenshot()
        Image.fromarray(before).save(out / "viewer-scene.png")
        canvas = _canvas(before)
        assert canvas.std() > 10 and len(np.unique(canvas.reshape(-1, 3), axis=0)) > 200, "the scene view is blank"

        assert session.detect(DetectSettings(prompt=session.scene.prompts[0], n=64, steps=10))
        assert session.wait(120) is not None
        time.sleep(8)
        after = devtools.screenshot()
        Image.fromarray(after).save(out / "viewer-detected.png")
        changed = (np.abs(_canvas(after) - _canvas(before)).sum(-1) > 30).mean()
        assert changed > 0.002, f"only {changed:.4%} of the 3D view changed after the detection"
    finally:
        viewer.stop()
