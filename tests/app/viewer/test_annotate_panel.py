"""The viewer's Annotate mode driven in-process: decisions land in the store at once, conflicts are refused."""

import json
import sqlite3

import numpy as np
import pytest
import viser

from annotate.doubt.doubt_features import grasp_centres
from annotate.lift_job import lift_dataset
from annotate.review.review_store import ReviewStore
from app.cli import main
from app.clouds.scene_sources import open_source
from app.viewer.session import CAMERA_TO_WORLD
from app.viewer.panels.annotate_panel import ALL_SCENES, BY_INDEX, SCENE_BY_SCENE, THIS_SCENE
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


def _session(server, lifted, name, order=BY_INDEX):
    s = ViewerTab(ViewerSession(server, open_source(lifted), None), review_store=ReviewStore(lifted / "review.sqlite"))
    s.annotate.reviewer.value = name
    s.annotate.order.value = order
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


def test_doubt_order_steps_through_the_cli_queue_across_scenes(server, lifted, capsys):
    s = _session(server, lifted, "cat", order=ALL_SCENES)
    panel = s.annotate
    assert main(["review", "--store", str(lifted / "review.sqlite"), "--queue", "--json"]) == 0
    cli = [(e["scene"], e["object"], e["grasp"]) for e in json.loads(capsys.readouterr().out)]
    assert panel.queue() == cli, "the panel and `lgrasp6d review --queue` show one queue"
    doubts = [g.doubt for g in panel.rows]
    assert doubts == sorted(doubts, reverse=True) and doubts[0] > doubts[-1]
    first = panel.current
    assert (first.scene, first.obj, first.idx) == cli[0] and s.session.scene.id == first.scene
    assert "doubt" in panel.info.content and "wrong labels expected" in panel.progress_md.content
    camera = s.session.camera
    look = np.asarray(camera.look_at)
    assert np.linalg.norm(look - CAMERA_TO_WORLD @ grasp_centres(first.pose[None])[0]) < 1e-6, "the camera frames the grasp"
    assert panel.decide_selected("rejected")
    assert panel.current.status == "auto_ok" and (panel.current.scene, panel.current.obj, panel.current.idx) == cli[1]
    assert panel.queue() == cli[1:]
    panel.step(-1)
    assert panel.current.status == "rejected", "previous goes back to what was decided"
    panel.undo()
    assert panel.current.status == "auto_ok" and panel.queue() == cli


def _store_with_doubts(lifted, tmp_path, doubts: dict[tuple[str, int], float]) -> ReviewStore:
    """A copy of the lifted store whose listed objects' grasps all have the given doubt."""
    copy = tmp_path / "review.sqlite"
    copy.write_bytes((lifted / "review.sqlite").read_bytes())
    con = sqlite3.connect(copy)
    with con:
        for (scene, obj), doubt in doubts.items():
            assert con.execute("UPDATE doubts SET doubt = ? WHERE scene = ? AND obj = ?", (doubt, scene, obj)).rowcount > 0
    con.close()
    return ReviewStore(copy)


def test_accept_the_rest_only_where_few_errors_are_expected(server, lifted, tmp_path):
    scene = _session(server, lifted, "dan", order=THIS_SCENE).annotate.scene_id  # the scene a new tab opens
    store = ReviewStore(lifted / "review.sqlite")
    counts = {obj: sum(g.status == "auto_ok" for g in store.grasps(scene, obj)) for obj in store.objects(scene)}
    safe, risky = [obj for obj, n in sorted(counts.items()) if n >= 2][:2]
    # one object under the 1 % bar (0.2 % expected wrong), one far over it (50 %)
    store = _store_with_doubts(lifted, tmp_path, {(scene, safe): 0.002, (scene, risky): 0.5})
    s = ViewerTab(ViewerSession(server, open_source(lifted), None), review_store=store)
    panel = s.annotate
    panel.reviewer.value = "dan"
    panel.order.value = THIS_SCENE
    assert panel.scene_id == scene

    def select_waiting(obj: int) -> None:
        panel.select(next(k for k, g in enumerate(panel.rows) if (g.scene, g.obj) == (scene, obj) and g.status == "auto_ok"))

    select_waiting(risky)
    assert panel.accept_rest_of_object() == 0
    assert "Not accepted" in panel.info.content and "50.0%" in panel.info.content
    assert [g.status for g in store.grasps(scene, risky)].count("auto_ok") == counts[risky], "nothing decided"

    select_waiting(safe)
    assert panel.accept_rest_of_object() == counts[safe]
    after = [g for g in store.grasps(scene, safe) if g.status == "accepted"]
    assert len(after) == counts[safe] and {g.reviewer for g in after} == {"dan"}
    assert not [g for g in store.grasps(scene, safe) if g.status == "auto_ok"]
    assert [g.status for g in store.grasps(scene, risky)].count("auto_ok") == counts[risky], "only that object"


def test_the_panel_says_when_the_queue_is_done(server, lifted, tmp_path):
    copy = tmp_path / "review.sqlite"
    copy.write_bytes((lifted / "review.sqlite").read_bytes())
    s = ViewerTab(ViewerSession(server, open_source(lifted), None), review_store=ReviewStore(copy))
    panel = s.annotate
    panel.reviewer.value = "fay"
    panel.order.value = THIS_SCENE
    while panel.queue():
        assert panel.decide_selected("accepted")
    assert "Queue done" in panel.info.content and "0 waiting" in panel.progress_md.content
    assert ReviewStore(copy).progress(s.session.scene.id)["auto_ok"] == 0


@pytest.fixture(scope="module")
def ga6d_folder(tmp_path_factory):
    """A Grasp-Anything-6D folder with its own 6-D grasps and no 2D source (2 ga6d-style scenes)."""
    out = tmp_path_factory.mktemp("ga6d-review") / "set"
    assert main(["synth", "--style", "ga6d", "--out", str(out), "--scenes", "2", "--seed", "12", "--quiet"]) == 0
    return out


def test_a_ga6d_folder_gets_the_annotate_panel_and_the_api_serves_its_queue(server, ga6d_folder):
    """``lgrasp6d-viewer DATASET --review``: the store is made on first use; the panel and the API read the same queue."""
    from fastapi.testclient import TestClient

    from annotate.review.ga6d_import import review_store_for
    from app.api.service import create_app
    from app.api.state import ServiceState

    assert not (ga6d_folder / "review.sqlite").exists()
    store = review_store_for(ga6d_folder)
    assert (ga6d_folder / "review.sqlite").is_file() and store.progress()["total"] > 0
    again = review_store_for(ga6d_folder)  # a second start opens the store made by the first
    assert again.progress() == store.progress()
    s = ViewerTab(ViewerSession(server, open_source(ga6d_folder), None), review_store=store)
    s.annotate.reviewer.value = "ina"
    s.annotate.order.value = ALL_SCENES
    first = s.annotate.rows[s.annotate.cursor]
    assert first.doubt is not None and first.doubt == max(g.doubt for g in store.waiting())
    assert s.annotate.decide_selected("rejected")
    assert store.grasp(first.scene, first.obj, first.idx).status == "rejected"
    s.annotate.order.value = SCENE_BY_SCENE
    assert [(g.scene, g.obj, g.idx) for g in s.annotate.rows] == [(g.scene, g.obj, g.idx) for g in store.waiting(by="scene")]
    client = TestClient(create_app(ServiceState(open_source(ga6d_folder), None, "no model", store)))
    queue = client.get("/review/queue", params={"limit": 5}).json()
    assert queue["waiting"] == store.progress()["auto_ok"] and len(queue["queue"]) == 5
    top = queue["queue"][0]
    assert (top["scene"], top["object"], top["grasp"]) != (first.scene, first.obj, first.idx), "the decided grasp left the queue"
    assert top["doubt"] == round(store.waiting(limit=1)[0].doubt, 6)
