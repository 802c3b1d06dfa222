"""The Target panel in a real browser: headless Debian chromium clicks the cloud, and the object under the cursor
becomes the target (the click's ray, as viser sends it, is read in the right frame).

Same rules as ``test_browser.py``: driven over the Chrome DevTools Protocol, skipped without chromium.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from app.clouds.scene_sources import open_source
from app.viewer.main import Viewer
from app.viewer.panels.target_panel import WORLD_R

REPO = Path(__file__).resolve().parents[3]
CLICK = (560, 400)  # page pixels: left of the docked panel, over the demo table's objects


def _click(devtools, x, y) -> None:
    devtools.call("Input.dispatchMouseEvent", type="mouseMoved", x=x, y=y)
    devtools.call("Input.dispatchMouseEvent", type="mousePressed", x=x, y=y, button="left", buttons=1, clickCount=1)
    devtools.call("Input.dispatchMouseEvent", type="mouseReleased", x=x, y=y, button="left", buttons=0, clickCount=1)


def test_a_click_in_chromium_targets_the_point_under_the_cursor(chromium, project_by_hand, send_until_seen):
    viewer = Viewer(open_source(REPO / "scenes"), None, port=0)
    try:
        devtools = chromium()
        devtools.call("Page.enable")
        devtools.call("Page.navigate", url=viewer.url())
        devtools.wait_until(lambda: any(t.session.scene is not None for t in list(viewer.tabs.values())), 90,
                            "the viewer to open the demo scene")
        tab = next(iter(viewer.tabs.values()))
        panel = tab.target
        seen = []
        real = panel.click

        def recording(origin, direction):
            seen.append((np.array(origin, float), np.array(direction, float), tab.session.camera))
            return real(origin, direction)

        panel.click = recording
        panel.mode.value = "click"
        # the client must have the click callback before a click is sent
        send_until_seen(devtools, lambda: _click(devtools, *CLICK), seen, "the click to reach the viewer")
        assert seen, "no scene click arrived"
        devtools.wait_until(lambda: tab.session.pointed is not None, 30, "the clicked object to become the target")
        target = tab.session.pointed
        assert target.source == "clicked object" and 0 < target.object_points < 2000, "an object, not the table"
        assert f"target: clicked object ({target.object_points} points)" in panel.info.content
        # The target holds a point that the browser camera shows under the click (by hand: the pinhole of the
        # camera viser reports, its vertical field of view and aspect), within a few pixels.
        camera = seen[0][2]
        canvas = devtools.evaluate("(() => { const r = document.querySelector('canvas').getBoundingClientRect(); "
                                   "return [r.left, r.top, r.width, r.height]; })()")
        u, v, _ = project_by_hand(tab.session.scene.points[:, :3] @ WORLD_R.T, camera.wxyz, camera.position, camera.fov,
                                  camera.aspect)
        pixel = np.hypot(canvas[0] + canvas[2] * u - CLICK[0], canvas[1] + canvas[3] * v - CLICK[1])
        assert pixel[target.mask].min() < 6.0, f"the nearest target point is {pixel[target.mask].min():.1f} px from the click"
    finally:
        viewer.stop()
