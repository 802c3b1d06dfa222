"""A real browser: headless Debian chromium renders the viewer before and after a detection.

Driven over the Chrome DevTools Protocol; nothing is downloaded (the viser client ships in its
wheel). Screenshots go to pytest's temp folder, or to ``$LGRASP6D_SCREENSHOTS`` when set.
"""

from __future__ import annotations

import base64
import io
import itertools
import json
import os
import shutil
import socket
import subprocess
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from app.scene_sources import open_source
from app.viewer.main import Viewer
from app.viewer.session import DetectSettings
from model.detector import Detector

REPO = Path(__file__).resolve().parents[3]
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="Debian's chromium is not installed (the README's test set-up installs it)")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class DevTools:
    """The few CDP calls the test needs, on one page target."""

    def __init__(self, port: int, timeout: float = 30.0) -> None:
        from websockets.sync.client import connect

        deadline = time.monotonic() + timeout
        while True:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=2) as r:
                    pages = [t for t in json.load(r) if t["type"] == "page"]
                if pages:
                    break
            except OSError:
                pass
            if time.monotonic() > deadline:
                raise TimeoutError("chromium's DevTools endpoint did not come up")
            time.sleep(0.2)
        self.ws = connect(pages[0]["webSocketDebuggerUrl"], max_size=2**26, open_timeout=10)
        self.ids = itertools.count(1)

    def call(self, method: str, **params):
        msg_id = next(self.ids)
        self.ws.send(json.dumps({"id": msg_id, "method": method, "params": params}))
        while True:
            reply = json.loads(self.ws.recv(timeout=60))
            if reply.get("id") == msg_id:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return reply.get("result", {})

    def screenshot(self) -> np.ndarray:
        data = self.call("Page.captureScreenshot", format="png")["data"]
        return np.asarray(Image.open(io.BytesIO(base64.b64decode(data))).convert("RGB"))

    def close(self) -> None:
        self.ws.close()


def _wait(predicate, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise TimeoutError(f"timed out waiting for {what}")
        time.sleep(0.2)


def _canvas(img: np.ndarray) -> np.ndarray:
    """The 3D view: left of the docked control panel, below the software-rendering notice."""
    return img[170:, : int(img.shape[1] * 0.6)].astype(np.int16)


def test_chromium_renders_the_scene_and_the_detected_grippers(ckpt, tmp_path):
    out = Path(os.environ.get("LGRASP6D_SCREENSHOTS", tmp_path))
    out.mkdir(parents=True, exist_ok=True)
    viewer = Viewer(open_source(REPO / "scenes"), Detector.from_checkpoint(ckpt, device="cpu"), port=0)
    debug_port = _free_port()
    browser = subprocess.Popen(
        [
            CHROMIUM,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--enable-unsafe-swiftshader",
            "--use-gl=angle",
            "--use-angle=swiftshader",
            "--no-first-run",
            "--disable-extensions",
            f"--user-data-dir={tmp_path / 'profile'}",
            f"--remote-debugging-port={debug_port}",
            "--window-size=1280,800",
            "about:blank",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    devtools = None
    try:
        devtools = DevTools(debug_port)
        devtools.call("Page.enable")
        devtools.call("Page.navigate", url=viewer.url())
        _wait(lambda: any(s.scene is not None for s in list(viewer.sessions.values())), 90, "the viewer to open a scene")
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
        if devtools is not None:
            devtools.close()
        browser.terminate()
        try:
            browser.wait(10)
        except subprocess.TimeoutExpired:
            browser.kill()
        viewer.stop()
