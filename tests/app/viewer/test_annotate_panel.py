"""The viewer's Annotate mode driven in-process: decisions land in the store at once, conflicts are refused."""

import pytest
import viser

from annotate.lift_job import lift_dataset
from annotate.review_store import ReviewStore
from app.scene_sources import open_source
from app.viewer.session import ViewerSession
from app.viewer.tab import ViewerTab


@pytest.fixture(scope="module")
def lifted(synth_root, tmp_path_factory):
    out = tmp_path_factory.mktemp("lifted-viewer")
    lift_dataset(synth_root, out, progress=False)
    return out


@pytest.fixture
def server():
    srv = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    yield srv
    srv.stop()


def _session(server, lifted, name):
    s = ViewerTab(ViewerSession(server, open_source(lifted), None), review_store=ReviewStore(lifted / "review.sqlite"))
    s.annotate.reviewer.value = name
    return s


def test_accept_reject_undo_and_progress(server, lifted):
    s = _session(server, lifted, "ann")
    panel = s.annotate
    assert panel.rows and panel.cursor == 0
    first = panel.rows[0]
    assert panel.decide_selected("accepted")
    store = ReviewStore(lifted / "review.sqlite")
    assert store.grasp(first.scene, first.obj, first.idx).status == "accepted", "stored the moment it was made"
    assert panel.rows[panel.cursor].idx == first.idx + 1, "moves on to the next grasp"
    panel.decide_selected("rejected")
    assert "2 /" in panel.progress_md.content
    panel.undo()
    assert store.grasp(first.scene, first.obj, first.idx + 1).status in ("auto_ok", "auto_rejected")
    panel.filter.value = "accepted"
    assert [g.idx for g in panel.rows] == [first.idx]
    panel.filter.value = "all"
    n = panel.decide_all("auto_ok", "accepted")
    assert n > 0 and all(g.status != "auto_ok" for g in panel.rows)
    panel.select(3)
    assert "Grasp" in panel.info.content and panel.cursor == 3


def test_two_tabs_do_not_overwrite_each_other_silently(server, lifted):
    a, b = _session(server, lifted, "ann"), _session(server, lifted, "bob")
    a.scenes.step(+1), b.scenes.step(+1)
    target = a.annotate.rows[0]
    assert b.annotate.rows[0].idx == target.idx
    assert a.annotate.decide_selected("rejected")
    assert not b.annotate.decide_selected("accepted"), "bob's view was stale"
    assert "ann" in b.annotate.info.content and "Not recorded" in b.annotate.info.content
    store = ReviewStore(lifted / "review.sqlite")
    assert store.grasp(target.scene, target.obj, target.idx).status == "rejected"
    assert b.annotate.decide_selected("accepted"), "after the reload bob's decision is recorded"
