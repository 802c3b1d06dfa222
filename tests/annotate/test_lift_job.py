"""``lgrasp6d lift`` / ``review`` / ``export`` end to end on generated 2D scenes."""

import json
import shutil

import numpy as np
import pytest
from PIL import Image

from annotate.lift_job import lift_dataset, load_depth_map, parse_shard
from annotate.review.review_store import ReviewStore
from app.cli import main
from model.errors import InputError
from model.io.ga6d_io import Dataset


@pytest.fixture(scope="module")
def lifted(synth_root, tmp_path_factory):
    out = tmp_path_factory.mktemp("lifted")
    assert main(["lift", "--src", str(synth_root), "--out", str(out), "--workers", "2"]) == 0
    return out


def test_lift_writes_a_dataset_and_every_grasp_to_the_store(synth_root, lifted):
    ds = Dataset(lifted)
    src_ids = sorted(p.stem for p in (synth_root / "image").iterdir())
    assert ds.scene_ids() == src_ids
    store = ReviewStore(lifted / "review.sqlite")
    for sid in src_ids:
        scene = ds.load_scene(sid)
        assert scene.points.shape == (8192, 6) and scene.prompts
        for i, g in scene.grasps.items():
            rows = store.grasps(sid, i)
            passed = [r for r in rows if r.status == "auto_ok"]
            assert len(passed) == len(g.widths)
            assert np.array_equal(np.array([r.pose for r in passed]).reshape(-1, 4, 4), g.poses)
            assert all(r.reason for r in rows if r.status == "auto_rejected")
            # the command asks the shipped checkpoint's opinion for every passed grasp's doubt
            assert all(0 <= r.parts["evaluator"] <= 1 and np.isfinite(r.parts["agreement"]) for r in passed)


def test_re_running_skips_finished_scenes_and_shards_split_the_work(synth_root, lifted, tmp_path):
    report = lift_dataset(synth_root, lifted, progress=False)
    assert report.lifted == [] and len(report.skipped) == 3
    a = lift_dataset(synth_root, tmp_path / "a", shard=(0, 2), progress=False)
    b = lift_dataset(synth_root, tmp_path / "b", shard=(1, 2), progress=False)
    assert sorted(a.lifted + b.lifted) == sorted(Dataset(lifted).scene_ids()) and not set(a.lifted) & set(b.lifted)
    one = a.lifted[0]
    assert (tmp_path / "a" / "pc" / f"{one}.npy").read_bytes() == (lifted / "pc" / f"{one}.npy").read_bytes()


def test_without_depth_the_command_stops_clearly(synth_root, tmp_path, capsys):
    src = tmp_path / "src"
    shutil.copytree(synth_root, src, ignore=shutil.ignore_patterns("depth"))
    assert main(["lift", "--src", str(src), "--out", str(tmp_path / "o")]) == 2
    assert "no depth maps" in capsys.readouterr().err


def test_depth_png_in_millimetres_and_bad_shards(tmp_path):
    Image.fromarray(np.full((4, 5), 750, np.uint16)).save(tmp_path / "s.png")
    assert np.allclose(load_depth_map(tmp_path, "s"), 0.75)
    assert parse_shard("1/3") == (1, 3)
    for bad in ("3/3", "x/2", "1"):
        with pytest.raises(InputError):
            parse_shard(bad)


def test_review_then_export_gives_exactly_the_accepted_grasps(lifted, tmp_path, capsys):
    store_path = lifted / "review.sqlite"
    store = ReviewStore(store_path)
    sid = store.scenes()[0]
    assert main(["review", "--store", str(store_path), "--scene", sid, "--object", "0", "--accept", "0,2,3", "--reject", "1", "--reviewer", "ann"]) == 0
    assert main(["review", "--store", str(store_path), "--undo", "--reviewer", "ann"]) == 0  # takes back the reject
    out = tmp_path / "export"
    assert main(["export", "--store", str(store_path), "--data", str(lifted), "--out", str(out)]) == 0
    capsys.readouterr()
    assert main(["info", str(out), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["grasps"] == 3 and not info["problems"]
    exported = Dataset(out).load_grasps(sid, 0)
    accepted = [g for g in store.grasps(sid, 0) if g.status == "accepted"]
    assert exported.poses.tobytes() == np.stack([g.pose for g in accepted]).tobytes()
    review = json.loads((out / "review.json").read_text())
    statuses = {(r["scene"], r["object"], r["index"]): r["status"] for r in review["grasps"]}
    assert statuses[(sid, 0, 1)] == "auto_ok" and statuses[(sid, 0, 0)] == "accepted"
    with_auto = tmp_path / "with-auto"
    assert main(["export", "--store", str(store_path), "--data", str(lifted), "--out", str(with_auto), "--include", "auto_ok"]) == 0
    n_auto = sum(1 for g in store.grasps() if g.status in ("auto_ok", "accepted"))
    assert sum(len(Dataset(with_auto).load_grasps(s, i).widths) for s in Dataset(with_auto).scene_ids() for i in Dataset(with_auto).files(s).grasps) == n_auto


def _lifted_bytes(root) -> dict:
    """Every file the lift wrote (the review store aside), and every grasp row the store holds (the machine's verdict,
    not a reviewer's decision: other tests decide grasps of the shared lift)."""
    files = {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file() and "review" not in p.name}
    store = ReviewStore(root / "review.sqlite")
    rows = [(g.scene, g.obj, g.idx, g.auto, g.reason, g.doubt, g.reasons, g.parts, g.pose.tobytes(), g.width)
            for g in store.grasps()]
    store.close()
    return {"files": files, "rows": rows}


def _first_difference(a: list, b: list) -> str:
    fields = ("scene", "obj", "idx", "auto", "reason", "doubt", "reasons", "parts", "pose", "width")
    for x, y in zip(a, b):
        if x != y:
            return f"{x[:3]}: " + ", ".join(f"{f} {u!r} != {v!r}" for f, u, v in zip(fields, x, y) if u != v)
    return "same rows"


def test_one_process_writes_the_bytes_two_workers_write(synth_root, lifted, tmp_path):
    """The model's opinion included: each worker loads the model once; the files and the store equal one process's."""
    one = tmp_path / "one"
    assert main(["lift", "--src", str(synth_root), "--out", str(one), "--executor", "local"]) == 0
    a, b = _lifted_bytes(one), _lifted_bytes(lifted)
    assert a["files"].keys() == b["files"].keys() and a["files"] == b["files"]
    assert len(a["rows"]) == len(b["rows"]) > 0
    assert a["rows"] == b["rows"], _first_difference(a["rows"], b["rows"])


def test_a_checkpoint_that_cannot_load_stops_the_workers_clearly(synth_root, tmp_path, capsys):
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    rc = main(["lift", "--src", str(synth_root), "--out", str(tmp_path / "o"), "--workers", "2", "--checkpoint", str(bad)])
    assert rc == 2 and "bad.pt" in capsys.readouterr().err


def _kill_a_running_actor(stop, killed: list) -> None:
    """Watch this machine's Ray actors; SIGKILL the first one seen running a task (a lost worker mid-job)."""
    import os
    import signal
    import time
    from pathlib import Path

    while not stop.is_set() and not killed:
        for proc in Path("/proc").iterdir():
            try:
                title = (proc / "cmdline").read_bytes().split(b"\0")[0]
            except OSError:
                continue
            if title.startswith(b"ray::_Actor.run"):
                os.kill(int(proc.name), signal.SIGKILL)
                killed.append(int(proc.name))
                return
        time.sleep(0.05)


def test_lifting_on_ray_with_a_worker_killed_mid_job_writes_what_one_process_writes(synth_root, lifted, tmp_path):
    """A local Ray cluster the test starts: one actor is killed while it lifts; its task goes to a fresh actor, and
    the files and the store are those of one process (nothing lost, nothing written twice)."""
    import threading

    ray = pytest.importorskip("ray", reason='Ray is optional: pip install -e ".[ray,test]" to run the Ray tests')
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, object_store_memory=200 * 2**20)
    stop, killed = threading.Event(), []
    killer = threading.Thread(target=_kill_a_running_actor, args=(stop, killed), daemon=True)
    killer.start()
    try:
        out = tmp_path / "ray"
        report = lift_dataset(synth_root, out, progress=False, executor="ray", workers=2,
                              opinion=_shipped_opinion())
    finally:
        stop.set()
        killer.join()
        ray.shutdown()
    assert killed, "a worker was killed mid-job"
    assert sorted(report.lifted) == sorted(Dataset(lifted).scene_ids()) and not report.failed
    assert _lifted_bytes(out) == _lifted_bytes(lifted)


def _shipped_opinion():
    from annotate.doubt.model_opinion import OpinionSource
    from model.sampling.default_checkpoint import resolve_checkpoint

    return OpinionSource(str(resolve_checkpoint(None)), None)
