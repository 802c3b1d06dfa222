"""A real browser reviews the doubt queue with keys: A accepts, R rejects, P goes back, U undoes, N moves on,
and the store holds each decision. Also times the keys against clicking the panel's buttons (the
figures ``benchmarks/bench_review_keys.py`` prints)."""

from __future__ import annotations

import json
import os
import statistics
import time
from pathlib import Path

from annotate.review.review_store import ReviewStore
from app.clouds.scene_sources import open_source
from app.viewer.main import Viewer

KEYS = {"A": ("a", "KeyA", 65), "R": ("r", "KeyR", 82), "N": ("n", "KeyN", 78), "P": ("p", "KeyP", 80), "U": ("u", "KeyU", 85)}
DECISIONS = int(os.environ.get("LGRASP6D_REVIEW_DECISIONS", "6"))  # per way of deciding (keys, then buttons)

CLICK_POINT = """(() => {
  const b = [...document.querySelectorAll('button')].find(b => b.textContent.trim() === %s);
  if (!b) return null;
  b.scrollIntoView({block: 'center'});
  const r = b.getBoundingClientRect();
  const x = r.x + r.width / 2, y = r.y + r.height / 2;
  return b.contains(document.elementFromPoint(x, y)) ? [x, y] : null;  // null while the panel is still reflowing
})()"""


def _press(devtools, key: str) -> None:
    k, code, vk = KEYS[key]
    devtools.call("Input.dispatchKeyEvent", type="keyDown", key=k, code=code, windowsVirtualKeyCode=vk, text=k)
    devtools.call("Input.dispatchKeyEvent", type="keyUp", key=k, code=code, windowsVirtualKeyCode=vk)


def _click(devtools, label: str) -> None:
    point = []
    devtools.wait_until(lambda: point.append(devtools.evaluate(CLICK_POINT % json.dumps(label))) or point[-1], 10, label)
    x, y = point[-1]
    devtools.call("Input.dispatchMouseEvent", type="mousePressed", x=x, y=y, button="left", buttons=1, clickCount=1)
    devtools.call("Input.dispatchMouseEvent", type="mouseReleased", x=x, y=y, button="left", buttons=0, clickCount=1)


def _act(devtools, panel, action, tries: int = 1) -> float:
    """Seconds from sending the key or click to the panel showing the next grasp.

    A click can land while the panel reflows after a scene change and miss its button; ``tries``
    sends it again then (the time counts from the first one, as a user's would).
    """
    before = panel.shown_at
    t0 = time.perf_counter()
    for attempt in range(tries):
        action()
        try:
            devtools.wait_until(lambda: panel.shown_at is not None and panel.shown_at != before,
                                30 if attempt == tries - 1 else 3, "the next grasp to be shown")
            break
        except TimeoutError:
            if attempt == tries - 1:
                raise
    return panel.shown_at - t0


def test_chromium_reviews_the_queue_with_keys(noisy_lifted, chromium):
    store_path = noisy_lifted.parent / "browser-review.sqlite"
    store_path.write_bytes((noisy_lifted / "review.sqlite").read_bytes())
    viewer = Viewer(open_source(noisy_lifted), None, port=0, review_store=ReviewStore(store_path))
    try:
        devtools = chromium()
        devtools.call("Page.navigate", url=viewer.url())
        devtools.wait_until(lambda: any(t.annotate is not None and t.annotate.current is not None
                                        for t in list(viewer.tabs.values())), 90, "the review queue to be shown")
        panel = next(iter(viewer.tabs.values())).annotate
        panel.reviewer.value = "keys"
        devtools.wait_until(lambda: devtools.evaluate(CLICK_POINT % json.dumps("Accept (A)")) is not None, 30, "the panel")
        devtools.evaluate("document.activeElement && document.activeElement.blur()")
        store = ReviewStore(store_path)
        queue = panel.queue()

        _act(devtools, panel, lambda: _press(devtools, "A"))
        _act(devtools, panel, lambda: _press(devtools, "R"))
        assert store.grasp(*queue[0]).status == "accepted" and store.grasp(*queue[0]).reviewer == "keys"
        assert store.grasp(*queue[1]).status == "rejected"
        assert (panel.current.scene, panel.current.obj, panel.current.idx) == queue[2], "on to the next waiting grasp"
        _act(devtools, panel, lambda: _press(devtools, "P"))
        assert (panel.current.scene, panel.current.obj, panel.current.idx) == queue[1]
        _act(devtools, panel, lambda: _press(devtools, "U"))
        assert store.grasp(*queue[1]).status == "auto_ok", "undo took the rejection back"
        _act(devtools, panel, lambda: _press(devtools, "N"))
        assert (panel.current.scene, panel.current.obj, panel.current.idx) == queue[2]

        timings = {}
        for way, act in (("keys", lambda k: _press(devtools, k)),
                         ("buttons", lambda k: _click(devtools, {"A": "Accept (A)", "R": "Reject (R)"}[k]))):
            t0 = time.perf_counter()
            lat = []
            for i in range(DECISIONS):
                lat.append(_act(devtools, panel, lambda k="AR"[i % 2]: act(k), tries=1 if way == "keys" else 3))
            timings[way] = {"decisions": DECISIONS, "per_minute": 60 * DECISIONS / (time.perf_counter() - t0),
                            "median_ms": 1000 * statistics.median(lat),
                            "p90_ms": 1000 * statistics.quantiles(lat, n=10)[-1], "max_ms": 1000 * max(lat)}
        history = [h for h in store.history() if h["reviewer"] == "keys" and not h["undone"]]
        assert len(history) == 2 + 2 * DECISIONS - 1, "every key and click is one stored decision"
        out = os.environ.get("LGRASP6D_REVIEW_TIMINGS")
        if out:
            Path(out).write_text(json.dumps(timings, indent=1) + "\n")
    finally:
        viewer.stop()
