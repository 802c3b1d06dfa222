"""The dashboard in headless chromium: it loads the summary and progress, and its export button writes files."""

import os
from pathlib import Path

import numpy as np
from PIL import Image

from annotate.lift_job import lift_dataset
from annotate.review.review_store import ReviewStore
from app.api.server import BackgroundServer
from app.api.service import ServiceState
from app.clouds.scene_sources import open_source


def test_dashboard_shows_progress_and_exports(synth_root, tmp_path, chromium):
    data = tmp_path / "lifted"
    lift_dataset(synth_root, data, progress=False)
    store = ReviewStore(data / "review.sqlite")
    sid = store.scenes()[0]
    store.decide(sid, 0, [0, 1, 2], "accepted", "ann")
    server = BackgroundServer(ServiceState(open_source(data), None, "no model in this test", store), port=0).start()
    out = Path(os.environ.get("LGRASP6D_SCREENSHOTS", tmp_path))
    out.mkdir(parents=True, exist_ok=True)
    try:
        page = chromium()
        page.call("Page.enable")
        page.call("Page.navigate", url=f"http://127.0.0.1:{server.port}/")
        page.wait_until(lambda: page.evaluate("document.body.dataset.ready") == "1", 60, "the dashboard to load")
        assert page.evaluate("document.querySelectorAll('#progress tbody tr').length") == 3
        assert "3 of" in page.evaluate("document.querySelector('#overall').textContent")
        shot = page.screenshot()
        Image.fromarray(shot).save(out / "dashboard.png")
        assert shot.std() > 5 and len(np.unique(shot.reshape(-1, 3), axis=0)) > 50, "the dashboard is blank"
        page.evaluate("document.querySelector('#export-name').value = 'from-browser'; document.querySelector('#export').click()")
        page.wait_until(lambda: page.evaluate("document.querySelector('#export-result').dataset.done") == "1", 60, "the export")
        exported = data / "exports" / "from-browser"
        assert (exported / "review.json").is_file() and (exported / "grasp" / f"{sid}_0").is_file()
        Image.fromarray(page.screenshot()).save(out / "dashboard-exported.png")
    finally:
        server.stop()
