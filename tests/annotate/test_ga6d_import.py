"""``review --init``: a Grasp-Anything-6D dataset's own grasps in a review store, problems reported, resumable, decisions kept."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from annotate.review.ga6d_import import import_dataset
from annotate.review.plant_noise import plant_dataset
from annotate.review.review_store import REJECTED, ReviewStore
from app.cli import main
from model.io.ga6d_io import Dataset


@pytest.fixture(scope="module")
def ga6d_root(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("ga6d") / "set"
    assert main(["synth", "--style", "ga6d", "--out", str(out), "--scenes", "3", "--seed", "6", "--quiet"]) == 0
    return out


def test_every_grasp_file_is_imported_with_a_cloud_only_doubt(ga6d_root, tmp_path):
    store = ReviewStore(tmp_path / "r.sqlite", create=True)
    report = import_dataset(ga6d_root, store, with_model=False)
    ds = Dataset(ga6d_root)
    expected = sum(len(ds.load_grasps(s, o).widths) for s in ds.scene_ids() for o in ds.files(s).grasps)
    assert report.grasps == expected == store.progress()["total"] and report.unscored == 0 and report.problems == []
    g = store.waiting(limit=1)[0]
    assert 0.0 <= g.doubt <= 1.0 and "facing" in g.parts and np.isnan(g.parts.get("duplicate_2d", np.nan))
    src = ds.load_grasps(g.scene, g.obj)
    np.testing.assert_array_equal(g.pose, src.poses[g.idx]), "the stored pose is the dataset's, bit for bit"


def test_a_rerun_resumes_keeps_decisions_and_rewrites_a_changed_scene(ga6d_root, tmp_path):
    root = tmp_path / "set"
    shutil.copytree(ga6d_root, root)
    store = ReviewStore(tmp_path / "r.sqlite", create=True)
    import_dataset(root, store, with_model=False)
    g = store.waiting(limit=1)[0]
    store.decide(g.scene, g.obj, [g.idx], REJECTED, "ana")
    again = import_dataset(root, store, with_model=False)
    assert again.written == 0 and again.resumed == again.scenes, "nothing changed: every scene is skipped"
    # the dataset changes (a re-download): that scene is written again, the decision stays
    victim = root / "grasp" / f"{g.scene}_{g.obj}"
    victim.write_bytes(victim.read_bytes())  # same bytes, a new time: the scene's record differs
    third = import_dataset(root, store, with_model=False)
    assert third.written == 1 and store.grasp(g.scene, g.obj, g.idx).status == REJECTED


def test_broken_and_unmatched_files_are_reported_and_the_import_goes_on(ga6d_root, tmp_path):
    root = tmp_path / "set"
    shutil.copytree(ga6d_root, root)
    scenes = Dataset(root).scene_ids()
    (root / "pc" / f"{scenes[0]}.npy").write_bytes(b"")  # an empty cloud
    (root / "pc" / f"{scenes[1]}.npy").unlink()  # grasps of a scene whose cloud is missing
    first_mask = sorted((root / "pc_mask").glob(f"{scenes[2]}_*.npy"))[0]
    first_mask.unlink()  # an object without a mask: imported, unscored
    store = ReviewStore(tmp_path / "r.sqlite", create=True)
    report = import_dataset(root, store, with_model=False)
    reasons = [p["reason"] for p in report.problems]
    assert any("cloud cannot be read" in r for r in reasons) and any("no cloud" in r for r in reasons)
    assert any("without a doubt score" in r for r in reasons)
    assert store.scenes() == [scenes[2]] and report.unscored > 0
    entry = [e for e in store.waiting() if e.doubt is None]
    assert entry, "unscored grasps wait last, doubt None"


def test_the_real_fixtures_report_their_unmatched_grasp_files(samples_root, tmp_path, capsys):
    """The public samples are partial: grasp files of scenes whose cloud is not among them."""
    store = tmp_path / "r.sqlite"
    assert main(["review", "--init", str(samples_root), "--store", str(store), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    ds = Dataset(samples_root)
    unmatched = [ds.label("grasp", n) for s in ds.scene_ids() if ds.files(s).pc is None for n in ds.files(s).grasps.values()]
    reported = {p["file"] for p in out["problems"] if "no cloud" in p["reason"]}
    assert unmatched and set(unmatched) <= reported, "every grasp file without its cloud is named"
    assert out["scenes"] == sum(1 for s in ds.scene_ids() if ds.files(s).grasps), "and the import went through them all"


def test_planted_errors_come_early_in_the_queue(ga6d_root, tmp_path):
    """The cloud-only doubt orders planted 6-D errors ahead of clean labels (a small set; the benchmark measures at scale)."""
    noisy = tmp_path / "noisy"
    planted = plant_dataset(ga6d_root, noisy, 0.1, seed=8).planted
    store = ReviewStore(tmp_path / "r.sqlite", create=True)
    import_dataset(noisy, store, with_model=False)
    queue = store.waiting()
    wrong = {(p.scene, p.object, p.grasp) for p in planted}
    head = queue[: len(queue) // 4]
    found = sum((g.scene, g.obj, g.idx) in wrong for g in head) / len(wrong)
    assert found >= 0.5, f"only {found:.2f} of the planted errors in the first quarter of the queue"


def test_import_decide_export_import_keeps_every_decision(ga6d_root, tmp_path):
    from annotate.review.export import export_reviewed

    store = ReviewStore(tmp_path / "a.sqlite", create=True)
    import_dataset(ga6d_root, store, with_model=False)
    head = store.waiting(limit=6)
    decided = {}
    for k, g in enumerate(head):
        status = REJECTED if k % 2 else "accepted"
        store.decide(g.scene, g.obj, [g.idx], status, f"rev{k % 3}")
        decided[(g.scene, g.obj, g.idx)] = (status, f"rev{k % 3}", store.grasp(g.scene, g.obj, g.idx).at)
    out = tmp_path / "export"
    export_reviewed(store, ga6d_root, out, include_all=True)
    again = ReviewStore(tmp_path / "b.sqlite", create=True)
    report = import_dataset(out, again, with_model=False)
    assert report.restored == len(decided)
    assert again.progress() == store.progress(), "the same grasps, the same statuses"
    for (scene, obj, idx), (status, reviewer, at) in decided.items():
        g = again.grasp(scene, obj, idx)
        assert (g.status, g.reviewer, g.at) == (status, reviewer, at)
        np.testing.assert_array_equal(g.pose, store.grasp(scene, obj, idx).pose)
    assert import_dataset(out, again, with_model=False).restored == 0, "a re-run adds no decision twice"
    # the default export holds the accepted grasps only: their decisions come back on the rows they were written to
    accepted_only = tmp_path / "accepted"
    export_reviewed(store, ga6d_root, accepted_only)
    third = ReviewStore(tmp_path / "c.sqlite", create=True)
    import_dataset(accepted_only, third, with_model=False)
    assert third.progress()["accepted"] == sum(s == "accepted" for s, *_ in decided.values()) == third.progress()["total"]


def test_serve_review_serves_the_queue_of_a_folder_without_a_store(ga6d_root, tmp_path, ckpt):
    from app.cli import build_parser
    from app.commands.serve import build_state

    folder = tmp_path / "set"
    shutil.copytree(ga6d_root, folder)
    args = build_parser("serve").parse_args(["serve", str(folder), "--review", "--checkpoint", str(ckpt)])
    state = build_state(args)
    assert state.store is not None and (folder / "review.sqlite").is_file() and state.store.progress()["total"] > 0


def test_a_grasp_file_that_shrinks_below_a_decision_is_reported_not_lost(ga6d_root, tmp_path):
    from model.io import ga6d_io

    root = tmp_path / "set"
    shutil.copytree(ga6d_root, root)
    store = ReviewStore(tmp_path / "r.sqlite", create=True)
    import_dataset(root, store, with_model=False)
    ds = Dataset(root)
    sid = ds.scene_ids()[0]
    obj = sorted(ds.files(sid).grasps)[0]
    g = ds.load_grasps(sid, obj)
    last = len(g.widths) - 1
    store.decide(sid, obj, [last], REJECTED, "ana")
    ga6d_io.write_grasps(root, sid, obj, g.poses[:2], g.widths[:2])  # a re-download with fewer grasps
    report = import_dataset(root, store, with_model=False)
    assert any("not re-imported" in p["reason"] and str(last) in p["reason"] for p in report.problems)
    assert store.grasp(sid, obj, last).status == REJECTED, "the decision is kept"
    again = import_dataset(root, store, with_model=False)
    assert any("not re-imported" in p["reason"] for p in again.problems), "and it is tried, and reported, again"


def test_a_resumed_run_reports_its_problems_again_and_an_interrupted_first_import_finishes(ga6d_root, tmp_path):
    from annotate.review.ga6d_import import review_store_for

    root = tmp_path / "set"
    shutil.copytree(ga6d_root, root)
    first_mask = sorted((root / "pc_mask").glob("*_0.npy"))[0]
    first_mask.unlink()
    store = ReviewStore(tmp_path / "r.sqlite", create=True)
    one = import_dataset(root, store, with_model=False)
    two = import_dataset(root, store, with_model=False)
    assert two.written == 0 and two.problems == one.problems and one.problems
    # a first import stopped after one scene (Ctrl-C): the next start finishes it
    part = ReviewStore(tmp_path / "part.sqlite", create=True)
    from annotate.review import ga6d_import

    real = ga6d_import._write_scene
    calls = []

    def stop_after_one(*args):
        if calls:
            raise KeyboardInterrupt
        calls.append(1)
        real(*args)

    ga6d_import._write_scene = stop_after_one
    try:
        with pytest.raises(KeyboardInterrupt):
            import_dataset(root, part, with_model=False)
    finally:
        ga6d_import._write_scene = real
    assert len(part.scenes()) == 1
    finished = review_store_for(root, tmp_path / "part.sqlite")
    assert finished.progress() == store.progress()


def test_an_undone_decision_stays_undone_and_machine_verdicts_travel_with_an_export(ga6d_root, tmp_path):
    from annotate.review.export import export_reviewed

    store = ReviewStore(tmp_path / "a.sqlite", create=True)
    import_dataset(ga6d_root, store, with_model=False)
    a, b = store.waiting(limit=2)
    store.decide(a.scene, a.obj, [a.idx], "accepted", "ana")
    store.put_lifted(b.scene, b.obj, *(lambda gs: (np.stack([g.pose for g in gs]), np.array([g.width for g in gs]),
                                                   ["collision" if g.idx == b.idx else None for g in gs]))(store.grasps(b.scene, b.obj)))
    out = tmp_path / "export"
    export_reviewed(store, ga6d_root, out, include_all=True)
    again = ReviewStore(tmp_path / "b.sqlite", create=True)
    import_dataset(out, again, with_model=False)
    assert again.grasp(b.scene, b.obj, b.idx).status == "auto_rejected" and again.grasp(b.scene, b.obj, b.idx).reason == "collision"
    assert again.grasp(a.scene, a.obj, a.idx).status == "accepted"
    again.undo("ana")
    victim = out / "grasp" / f"{a.scene}_{a.obj}"
    victim.write_bytes(victim.read_bytes())  # the export's files change: the scene is read again
    import_dataset(out, again, with_model=False)
    assert again.grasp(a.scene, a.obj, a.idx).status == "auto_ok", "an undo is a decision too: not restored over"


def test_a_store_lifted_by_lift_is_not_mixed_with_an_import(ga6d_root, tmp_path):
    from annotate.review.review_store import ReviewError

    store = ReviewStore(tmp_path / "lifted.sqlite", create=True)
    store.put_lifted("some-scene", 0, np.tile(np.eye(4), (2, 1, 1)), np.full(2, 0.05), [None, "collision"])
    with pytest.raises(ReviewError, match="store of its own"):
        import_dataset(ga6d_root, store, with_model=False)


def test_two_workers_write_what_one_writes(ga6d_root, tmp_path):
    one, two = ReviewStore(tmp_path / "1.sqlite", create=True), ReviewStore(tmp_path / "2.sqlite", create=True)
    import_dataset(ga6d_root, one, with_model=False, workers=1)
    import_dataset(ga6d_root, two, with_model=False, workers=2)
    a, b = one.grasps(), two.grasps()
    assert [(g.scene, g.obj, g.idx, g.doubt, g.reasons) for g in a] == [(g.scene, g.obj, g.idx, g.doubt, g.reasons) for g in b]
    assert all(np.array_equal(x.pose, y.pose) for x, y in zip(a, b))


def test_ray_writes_what_one_process_writes(ga6d_root, tmp_path):
    """``review --init --executor ray`` on a local cluster the run starts itself: the same store as one process."""
    pytest.importorskip("ray", reason='Ray is optional: pip install -e ".[ray,test]" to run the Ray tests')
    one, ray_store = ReviewStore(tmp_path / "1.sqlite", create=True), ReviewStore(tmp_path / "r.sqlite", create=True)
    import_dataset(ga6d_root, one, with_model=False)
    report = import_dataset(ga6d_root, ray_store, with_model=False, workers=2, executor="ray")
    assert report.written == report.scenes
    a, b = one.grasps(), ray_store.grasps()
    assert [(g.scene, g.obj, g.idx, g.doubt, g.reasons) for g in a] == [(g.scene, g.obj, g.idx, g.doubt, g.reasons) for g in b]
