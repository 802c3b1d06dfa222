"""Label mode in a real browser: on a real Grasp-Anything-6D cloud, headless Debian chromium ticks *Select box*,
drags a box over the view, types a prompt, clicks *Name* and *Save*; the files appear and load back.

Same rules as ``test_browser.py``: driven over the Chrome DevTools Protocol, skipped without chromium; skipped
too without the real samples in ``../shared/fixtures/grasp-anything-6d`` (one cloud is copied to a temp folder,
so nothing is written beside the samples).
"""

from __future__ import annotations

import os
import shutil
import time
from pathlib import Path

import numpy as np
from PIL import Image

from annotate.labels.label_files import load_labels, read_manifest
from app.clouds.scene_sources import open_source
from app.viewer.panels.label_panel import WORLD_R
from app.viewer.main import Viewer

DRAG = ((380, 230), (700, 480))  # page pixels: left of the docked panel, below the software-rendering notice

CLICK_LABELLED = """(() => {
  const label = [...document.querySelectorAll('label')].find(l => l.textContent.trim() === %r);
  const box = label && document.getElementById(label.htmlFor);
  if (!box) return false;
  box.click();
  return true;
})()"""

def _button(text: str) -> str:
    return f"[...document.querySelectorAll('button')].find(b => b.textContent.trim() === {text!r})"


def _drag(devtools, start, end, steps: int = 8) -> None:
    devtools.call("Input.dispatchMouseEvent", type="mouseMoved", x=start[0], y=start[1])
    devtools.call("Input.dispatchMouseEvent", type="mousePressed", x=start[0], y=start[1], button="left", buttons=1, clickCount=1)
    for k in range(1, steps + 1):
        x, y = (start[0] + (end[0] - start[0]) * k / steps, start[1] + (end[1] - start[1]) * k / steps)
        devtools.call("Input.dispatchMouseEvent", type="mouseMoved", x=x, y=y, button="left", buttons=1)
    devtools.call("Input.dispatchMouseEvent", type="mouseReleased", x=end[0], y=end[1], button="left", buttons=0, clickCount=1)


def test_a_box_dragged_in_chromium_is_named_saved_and_loads_back(samples_root, tmp_path, chromium, project_by_hand,
                                                               send_until_seen):
    cloud = sorted((samples_root / "pc").glob("*.npy"))[0]
    root = tmp_path / "ds"
    (root / "pc").mkdir(parents=True)
    shutil.copy(cloud, root / "pc")
    scene_id = cloud.stem
    viewer = Viewer(open_source(root), None, port=0, labels_root=root)
    try:
        devtools = chromium()
        devtools.call("Page.enable")
        devtools.call("Page.navigate", url=viewer.url())
        devtools.wait_until(lambda: any(t.label is not None and t.label.labels is not None for t in list(viewer.tabs.values())),
                            90, "the viewer to open the scene with its Label panel")
        tab = next(iter(viewer.tabs.values()))
        panel = tab.label
        panel.refine.value = "box as drawn"  # the box's points exactly, whatever the cloud holds there
        seen = []
        real = panel.select_rect

        def recording(lo, hi, camera):  # what the viewer was sent, recorded once the box is applied
            snapshot = (tuple(lo), tuple(hi), np.array(camera.wxyz), np.array(camera.position), camera.fov, camera.aspect)
            changed = real(lo, hi, camera)
            seen.append(snapshot)
            return changed

        panel.select_rect = recording
        devtools.wait_until(lambda: devtools.evaluate(CLICK_LABELLED % "Select box") is True, 60, "the Select box checkbox")
        devtools.wait_until(lambda: panel.select_box.value is True, 30, "the tick to reach the viewer")
        # the client must have the rect-select switch before a drag draws a box
        send_until_seen(devtools, lambda: _drag(devtools, *DRAG), seen, "the dragged box to reach the viewer")
        assert seen, "no rect select arrived"
        lo, hi, wxyz, position, fov, aspect = seen[0]
        canvas = devtools.evaluate("(() => { const r = document.querySelector('canvas').getBoundingClientRect(); "
                                   "return [r.left, r.top, r.width, r.height]; })()")
        expect_lo = ((DRAG[0][0] - canvas[0] + 0.5) / canvas[2], (DRAG[0][1] - canvas[1] + 0.5) / canvas[3])
        assert np.allclose(lo, expect_lo, atol=0.01) and np.allclose(aspect, canvas[2] / canvas[3], rtol=0.02), (lo, expect_lo)
        # which points fall in the dragged box, by hand: into the browser camera's frame (x right, y down, z ahead),
        # then the pinhole with its vertical field of view and the canvas's aspect
        u, v, front = project_by_hand(panel.points[:, :3] @ WORLD_R.T, wxyz, position, fov, aspect)
        (u0, v0), (u1, v1) = np.minimum(lo, hi), np.maximum(lo, hi)
        expected = front & (u >= u0) & (u <= u1) & (v >= v0) & (v <= v1)
        assert expected.sum() > 20 and (~expected).sum() > 20, "the box covers part of the cloud"
        assert len(panel.labels) == 1 and np.array_equal(panel.labels.owner == 0, expected)

        prompt = "grasp the thing in the box"
        devtools.wait_until(lambda: devtools.focus_text_box_before("Name"), 30, "the Label panel's prompt box")
        devtools.call("Input.insertText", text=prompt)
        devtools.wait_until(lambda: panel.prompt.value == prompt, 30, "the typed prompt to reach the viewer")
        devtools.evaluate(f"{_button('Name')}.click()")
        devtools.wait_until(lambda: panel.labels.prompts == [prompt], 30, "the Name click")
        devtools.evaluate(f"{_button('Save')}.click()")
        devtools.wait_until(lambda: (root / "grasp_prompt" / f"{scene_id}.pkl").is_file(), 30, "the saved files")
        devtools.wait_until(lambda: not panel.dirty, 30, "the save to finish")
        assert (root / "pc_mask" / f"{scene_id}_0.npy").is_file()
        back = load_labels(root, scene_id, len(panel.points))
        assert back.prompts == [prompt] and np.array_equal(back.owner == 0, expected)
        assert read_manifest(root)["scenes"][scene_id]["steps"][0]["tool"] == "viewer box"
        out = Path(os.environ.get("LGRASP6D_SCREENSHOTS", tmp_path))
        out.mkdir(parents=True, exist_ok=True)
        time.sleep(2.0)  # software WebGL: let the labelled points be drawn
        Image.fromarray(devtools.screenshot()).save(out / "viewer-labelled.png")
    finally:
        viewer.stop()
