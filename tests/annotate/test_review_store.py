"""The review store: statuses, undo, conflicts between reviewers, and crash safety."""

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from annotate.review.review_store import ReviewConflict, ReviewError, ReviewStore


@pytest.fixture
def store(tmp_path):
    s = ReviewStore(tmp_path / "review.sqlite", create=True)
    poses = np.tile(np.eye(4), (4, 1, 1))
    poses[:, 0, 3] = np.arange(4) * 0.01
    s.put_lifted("scene-a", 0, poses, np.full(4, 0.05), [None, None, "collision", "misses_object"])
    return s


def test_machine_statuses_and_decisions(store):
    assert [g.status for g in store.grasps("scene-a", 0)] == ["auto_ok", "auto_ok", "auto_rejected", "auto_rejected"]
    store.decide("scene-a", 0, [0], "accepted", "ann")
    store.decide("scene-a", 0, [2], "accepted", "ann")
    store.decide("scene-a", 0, [1], "rejected", "bob")
    g = store.grasp("scene-a", 0, 2)
    assert g.status == "accepted" and g.reason == "collision" and g.reviewer == "ann" and g.at > 0
    p = store.progress()
    assert p == {"auto_ok": 0, "auto_rejected": 1, "accepted": 2, "rejected": 1, "total": 4, "reviewed": 3}
    assert np.array_equal(store.grasp("scene-a", 0, 3).pose[0, 3], 0.03)


def test_undo_takes_back_only_that_reviewers_latest(store):
    store.decide("scene-a", 0, [0], "accepted", "ann")
    store.decide("scene-a", 0, [1], "rejected", "bob")
    store.decide("scene-a", 0, [0], "rejected", "ann")
    assert store.undo("ann").status == "accepted"
    assert store.undo("ann").status == "auto_ok"
    assert store.grasp("scene-a", 0, 1).status == "rejected", "bob's decision is untouched"
    with pytest.raises(ReviewError, match="nothing of 'ann'"):
        store.undo("ann")
    assert len(store.history()) == 3, "undo keeps the log"


def test_a_second_reviewer_cannot_silently_overwrite(store):
    seen = store.grasp("scene-a", 0, 0).decision_id  # both tabs loaded the grasp undecided
    store.decide("scene-a", 0, [0], "accepted", "ann", expected={0: seen})
    with pytest.raises(ReviewConflict, match="changed to accepted by ann"):
        store.decide("scene-a", 0, [0], "rejected", "bob", expected={0: seen})
    assert store.grasp("scene-a", 0, 0).status == "accepted"
    fresh = store.grasp("scene-a", 0, 0).decision_id
    store.decide("scene-a", 0, [0], "rejected", "bob", expected={0: fresh})  # after reloading, bob may
    assert store.grasp("scene-a", 0, 0).status == "rejected"


def test_bad_requests_are_clear(store, tmp_path):
    with pytest.raises(ReviewError, match="'accepted' or 'rejected'"):
        store.decide("scene-a", 0, [0], "maybe", "ann")
    with pytest.raises(ReviewError, match="no lifted grasp"):
        store.decide("scene-a", 0, [9], "accepted", "ann")
    with pytest.raises(ReviewError, match="reviewer"):
        store.decide("scene-a", 0, [0], "accepted", " ")
    with pytest.raises(ReviewError, match="no review store"):
        ReviewStore(tmp_path / "missing.sqlite")
    junk = tmp_path / "junk.sqlite"
    junk.write_bytes(b"not a database at all" * 100)
    with pytest.raises(ReviewError, match="not a review store"):
        ReviewStore(junk)


def test_re_lifting_keeps_decisions(store):
    store.decide("scene-a", 0, [1], "accepted", "ann")
    store.put_lifted("scene-a", 0, np.tile(np.eye(4), (3, 1, 1)), np.full(3, 0.05), [None, None, None])
    assert [g.idx for g in store.grasps("scene-a", 0)] == [0, 1, 2]
    assert store.grasp("scene-a", 0, 1).status == "accepted"


_DECIDER = """
import sys, time
from annotate.review.review_store import ReviewStore
s = ReviewStore(sys.argv[1])
for i in range(1000):
    s.decide("scene-a", 0, [i % 4], "accepted" if i % 2 else "rejected", "ann")
    print(i, flush=True)
    time.sleep(0.002)
"""


def test_killed_process_loses_no_committed_decision(store, tmp_path):
    proc = subprocess.Popen([sys.executable, "-c", _DECIDER, str(store.path)], stdout=subprocess.PIPE, text=True,
                            cwd=os.getcwd(), env=dict(os.environ, PYTHONPATH=os.getcwd()))
    reported = -1
    deadline = time.monotonic() + 60
    while reported < 40 and time.monotonic() < deadline:
        reported = int(proc.stdout.readline())
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    after = ReviewStore(store.path)
    history = after.history()
    assert len(history) >= reported + 1, "every decision reported as made is in the store after SIGKILL"
    assert all(h["reviewer"] == "ann" for h in history)
    last = history[-1]
    assert after.grasp("scene-a", 0, last["idx"]).status == last["status"]


def _mixed_store(tmp_path):
    """Three scenes: scored and unscored objects, tied doubts, machine rejections, live and undone decisions."""
    from annotate.doubt.doubt import Doubt

    store = ReviewStore(tmp_path / "mixed.sqlite", create=True)
    rng = np.random.default_rng(4)
    for s in range(3):
        for obj in range(3):
            m = 6 + s + obj
            reasons = [None if rng.random() > 0.2 else "collision" for _ in range(m)]
            doubts = None if (s, obj) == (1, 2) else [Doubt(float(round(rng.random(), 1)), {}, []) for _ in range(m)]
            store.put_lifted(f"s{s}", obj, np.tile(np.eye(4), (m, 1, 1)), np.full(m, 0.05), reasons, doubts)
    store.put_lifted("s0", 1, np.tile(np.eye(4), (4, 1, 1)), np.full(4, 0.05), [None] * 4,
                     [Doubt(0.9, {}, [])] * 4)  # a re-import: fewer grasps, new doubts
    head = store.waiting(limit=5)
    store.decide(head[0].scene, head[0].obj, [head[0].idx], "rejected", "ana")
    store.decide(head[1].scene, head[1].obj, [head[1].idx], "accepted", "ben")
    store.decide(head[2].scene, head[2].obj, [head[2].idx], "accepted", "ana")
    store.undo("ana")
    return store


def test_the_store_wide_queue_and_counts_equal_the_row_by_row_answers(tmp_path):
    """A store of millions reads its queue's head along the doubt index and keeps its counts; the answers are the
    ones every row would give."""
    store = _mixed_store(tmp_path)
    for by in ("doubt", "scene"):
        full = [(g.scene, g.obj, g.idx) for g in store.waiting(by=by)]
        for limit in (1, 7, 30, len(full), len(full) + 5):
            assert [(g.scene, g.obj, g.idx) for g in store.waiting(limit=limit, by=by)] == full[:limit], (by, limit)
    assert any(g.doubt is None for g in store.waiting()), "unscored grasps wait, last"
    per_scene = [store.progress(s) for s in store.scenes()]
    overall = store.progress()
    assert overall == {k: sum(p[k] for p in per_scene) for k in overall}
    n, total = store.expected_errors()
    rows = store.waiting()
    assert n == len(rows) and total == pytest.approx(sum(0.5 if g.doubt is None else g.doubt for g in rows))
    # a store from before the kept counts counts once and keeps them
    con = store._con()
    with con:
        con.execute("DELETE FROM meta WHERE key = 'totals'")
    assert ReviewStore(tmp_path / "mixed.sqlite").progress() == overall
