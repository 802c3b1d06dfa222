"""The issue's checks on a generated run (conftest: 3 scenes, seed 7, with the 2D layout)."""

import numpy as np

from annotate.lift import ga2d_io
from annotate.lift.lift_convention import back_project, describable, intrinsics, pose_centre, pose_to_rect, rect_to_pose
from annotate.synth.synth import scene_id
from app.cli import main
from model.io.dataset_summary import summarize
from model.io.ga6d_io import Dataset
from model.geometry.gripper import gripper_collides, points_in_closing_volume

N_SCENES, SEED = 3, 7  # as in conftest.py


def _files(root):
    return {p.relative_to(root): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def test_info_reads_complete_scenes_without_problems(synth_root, capsys):
    summary = summarize(Dataset(synth_root))
    assert summary.scenes == summary.complete_scenes == N_SCENES
    assert summary.problems == []
    assert summary.point_clouds == N_SCENES and summary.grasps > 0
    assert main(["info", str(synth_root)]) == 0
    assert "problems" in capsys.readouterr().out


def test_scene_ids_are_stable(synth_root):
    # written out: ids are part of the on-disk format (file names, review databases, exports) and must not drift
    assert Dataset(synth_root).scene_ids() == ["synth-7-000000", "synth-7-000001", "synth-7-000002"]
    assert sorted(p.name for p in (synth_root / "pc").iterdir()) == [
        "synth-7-000000.npy", "synth-7-000001.npy", "synth-7-000002.npy"]
    assert scene_id(12, 345) == "synth-12-000345"


def test_grasps_are_collision_free_and_on_target(synth_root):
    ds = Dataset(synth_root)
    total = on_target = 0
    for sid in ds.scene_ids():
        scene = ds.load_scene(sid)
        for i, g in scene.grasps.items():
            assert 10 <= len(g.widths) <= 400
            assert not gripper_collides(scene.points, g.poses, g.widths, rule="reference").any()
            inside = points_in_closing_volume(scene.points, g.poses, g.widths)
            others = np.any([m for j, m in scene.masks.items() if j != i], axis=0)
            ok = inside[:, scene.masks[i]].any(1) & ~inside[:, others].any(1)
            total += len(ok)
            on_target += int(ok.sum())
    assert on_target / total >= 0.95


def test_masks_partition_object_points_and_prompts_are_unique(synth_root):
    ds = Dataset(synth_root)
    for sid in ds.scene_ids():
        scene = ds.load_scene(sid)
        masks = np.stack([scene.masks[i] for i in range(len(scene.prompts))])
        assert (masks.sum(0) <= 1).all() and (masks.sum(1) > 0).all()
        assert len(set(scene.prompts)) == len(scene.prompts)
        assert scene.points.shape == (8192, 6) and scene.points.dtype == np.float64


def test_same_bytes_with_two_workers(synth_root, tmp_path):
    out = tmp_path / "w2"
    assert main(["synth", "--out", str(out), "--scenes", str(N_SCENES), "--seed", str(SEED), "--workers", "2", "--grasp-anything-2d", "--quiet"]) == 0
    assert _files(out) == _files(synth_root)


def test_2d_layout_and_truth_follow_the_lift_convention(synth_root):
    K = intrinsics()
    ds = ga2d_io.GA2DDataset(synth_root)
    assert ds.scene_ids() == Dataset(synth_root).scene_ids()
    errors = []
    for sid in ds.scene_ids():
        s = ds.load_scene(sid)
        assert s.image.shape == (416, 416, 3) and s.depth.shape == (416, 416)
        assert sorted(s.masks) == sorted(s.rects) == sorted(s.truth) == list(range(len(s.prompts)))
        for i, rows in s.rects.items():
            truth = s.truth[i]
            assert len(rows) == len(truth.widths)
            if not len(rows):
                continue
            assert describable(truth.poses, tol_deg=1e-4).all()
            assert np.allclose(pose_to_rect(truth.poses, truth.widths, K)[:, [0, 1, 2, 4]], rows[:, [1, 2, 3, 5]], atol=1e-3)
            # the rectangle centres lie on the object mask
            assert s.masks[i][rows[:, 2].astype(int), rows[:, 1].astype(int)].all()
            # lifting with the depth map (bilinear between pixel centres) lands near the truth
            x, y = rows[:, 1] - 0.5, rows[:, 2] - 0.5
            c0, r0 = np.floor(x).astype(int), np.floor(y).astype(int)
            fx, fy = x - c0, y - r0
            d = s.depth
            z = (d[r0, c0] * (1 - fx) * (1 - fy) + d[r0, c0 + 1] * fx * (1 - fy) + d[r0 + 1, c0] * (1 - fx) * fy + d[r0 + 1, c0 + 1] * fx * fy)
            poses, widths = rect_to_pose(rows[:, 1:], z, K)
            errors.append(np.linalg.norm(pose_centre(poses) - pose_centre(truth.poses), axis=1))
            assert np.allclose(back_project(rows[:, 1], rows[:, 2], z, K), pose_centre(poses))
    errors = np.concatenate(errors)
    assert len(errors) > 50
    assert np.mean(errors < 0.005) >= 0.95


def test_scenes_of_another_run_in_out_are_kept_and_reported(tmp_path, capsys):
    import numpy as np

    from model.io.ga6d_io import write_points

    write_points(tmp_path, "my-own-scene", np.zeros((8, 6)))
    assert main(["synth", "--out", str(tmp_path), "--scenes", "1", "--seed", "3", "--quiet"]) == 0
    assert "1 scene(s) already in" in capsys.readouterr().err
    assert (tmp_path / "pc" / "my-own-scene.npy").is_file()
    assert Dataset(tmp_path).scene_ids() == ["my-own-scene", "synth-3-000000"]
