import os
import zipfile

import numpy as np
import pytest

from model.io import ga6d_io
from model.errors import DatasetError, LGrasp6DError
from model.io.ga6d_io import Dataset, Scene, write_grasps, write_mask, write_points, write_prompts, write_scene
from model.io.safe_pickle import dumps


def _zip_copy(src, dst, kinds=ga6d_io.KINDS):
    dst.mkdir()
    for kind in kinds:
        with zipfile.ZipFile(dst / f"{kind}.zip", "w", zipfile.ZIP_DEFLATED) as zf:
            for path in sorted((src / kind).iterdir()):
                zf.write(path, f"{kind}/{path.name}")
    return dst


def _tiny_scene(sid="s-1", n=32, seed=0):
    rng = np.random.default_rng(seed)
    points = np.concatenate([rng.normal(size=(n, 3)) * 0.1 + [0, 0, 0.7], rng.uniform(size=(n, 3))], 1)
    mask = np.zeros(n, bool)
    mask[: n // 2] = True
    poses = np.tile(np.eye(4), (3, 1, 1))
    poses[:, :3, 3] = rng.normal(size=(3, 3))
    return Scene(sid, points, {0: mask}, {0: ga6d_io.Grasps(poses, np.array([0.05, 0.1, 0.2]))}, ["Grasp the red mug"])


def test_every_real_sample_loads_and_counts_match(samples_root):
    ds = Dataset(samples_root)
    assert len(ds) == 190
    counts = dict(pc=0, masks=0, grasp_files=0, grasps=0, prompts=0)
    for scene, problems in ds.iter_checked():
        assert problems == []
        counts["pc"] += scene.points is not None
        counts["masks"] += len(scene.masks)
        counts["grasp_files"] += len(scene.grasps)
        counts["grasps"] += sum(len(g.widths) for g in scene.grasps.values())
        counts["prompts"] += scene.prompts is not None
        if scene.points is not None:
            assert scene.points.shape == (8192, 6) and scene.points.dtype == np.float64
    assert counts == dict(pc=40, masks=50, grasp_files=50, grasps=8060, prompts=50)


def test_write_read_round_trip_is_byte_identical(samples_root, tmp_path):
    ds = Dataset(samples_root)
    for sid in ds.scene_ids():
        write_scene(tmp_path, ds.load_scene(sid))
    for kind in ga6d_io.KINDS:
        original = sorted(p.name for p in (samples_root / kind).iterdir())
        assert sorted(p.name for p in (tmp_path / kind).iterdir()) == original
        for name in original:
            assert (tmp_path / kind / name).read_bytes() == (samples_root / kind / name).read_bytes(), f"{kind}/{name}"


def test_zipped_layout_reads_the_same(samples_root, tmp_path):
    zipped = Dataset(_zip_copy(samples_root, tmp_path / "z"))
    folder = Dataset(samples_root)
    assert zipped.layout() == dict.fromkeys(ga6d_io.KINDS, "zip")
    assert zipped.scene_ids() == folder.scene_ids()
    for sid in folder.scene_ids()[::7]:
        a, b = folder.load_scene(sid), zipped.load_scene(sid)
        assert (a.points is None) == (b.points is None) and a.prompts == b.prompts
        if a.points is not None:
            np.testing.assert_array_equal(a.points, b.points)
        for i in a.grasps:
            np.testing.assert_array_equal(a.grasps[i].poses, b.grasps[i].poses)


def test_listing_reads_no_file(samples_root, monkeypatch):
    def refuse(*_):
        raise AssertionError("a file was read while listing")

    monkeypatch.setattr(ga6d_io.FolderSource, "read", refuse)
    ds = Dataset(samples_root)
    assert len(ds.scene_ids()) == 190 and ds.files(ds.scene_ids()[0])


def test_partial_scenes_are_scenes(tmp_path):
    scene = _tiny_scene()
    write_points(tmp_path, "only-points", scene.points)
    write_prompts(tmp_path, "only-prompts", ["Give me the apple"])
    ds = Dataset(tmp_path)
    assert ds.scene_ids() == ["only-points", "only-prompts"]
    a = ds.load_scene("only-points")
    assert a.points.shape == (32, 6) and a.prompts is None and not a.complete
    assert ds.load_scene("only-prompts").prompts == ["Give me the apple"]


def test_complete_tiny_scene_round_trips(tmp_path):
    scene = _tiny_scene()
    write_scene(tmp_path, scene)
    back = Dataset(tmp_path).load_scene("s-1")
    assert back.complete
    np.testing.assert_array_equal(back.points, scene.points)
    np.testing.assert_array_equal(back.masks[0], scene.masks[0])
    np.testing.assert_array_equal(back.grasps[0].poses, scene.grasps[0].poses)
    assert back.prompts == scene.prompts
    assert not [p for p in tmp_path.rglob("*.tmp")]
    umask = os.umask(0)
    os.umask(umask)
    assert (tmp_path / "pc" / "s-1.npy").stat().st_mode & 0o777 == 0o666 & ~umask


def _plant(root, kind, name, data):
    (root / kind).mkdir(parents=True, exist_ok=True)
    (root / kind / name).write_bytes(data)


def test_bad_files_are_reported_and_never_stop_the_listing(tmp_path):
    good = _tiny_scene("good")
    write_scene(tmp_path, good)
    pc_bytes = (tmp_path / "pc" / "good.npy").read_bytes()
    rot = np.tile(np.eye(4), (1, 1, 1))
    rot[0, 0, 0] = 2.0
    nan_pc = good.points.copy()
    nan_pc[3, 1] = np.nan
    import io

    buf = io.BytesIO()
    np.save(buf, nan_pc)
    _plant(tmp_path, "pc", "trunc.npy", pc_bytes[:500])
    _plant(tmp_path, "pc", "empty.npy", b"")
    _plant(tmp_path, "pc", "nan.npy", buf.getvalue())
    _plant(tmp_path, "pc_mask", "cut_0.npy", (tmp_path / "pc_mask" / "good_0.npy").read_bytes()[:-4])
    _plant(tmp_path, "grasp", "shear_0", dumps((rot, np.array([0.1]))))
    _plant(tmp_path, "grasp", "wide_0", dumps((np.eye(4)[None], np.array([0.3]))))
    _plant(tmp_path, "grasp", "neg_0", dumps((np.eye(4)[None], np.array([0.0]))))
    _plant(tmp_path, "grasp_prompt", "notlist.pkl", dumps({"a": 1}))
    _plant(tmp_path, "grasp_prompt", "weird-name.txt", b"x")
    ds = Dataset(tmp_path)
    reasons = {}
    for scene, problems in ds.iter_checked():
        for p in problems:
            reasons[os.path.basename(p.file)] = p.reason
    assert "good" in ds.scene_ids() and ds.load_scene("good").complete
    assert "truncated" in reasons["trunc.npy"]
    assert "empty" in reasons["empty.npy"]
    assert "NaN" in reasons["nan.npy"]
    assert "truncated" in reasons["cut_0.npy"]
    assert "not rigid" in reasons["shear_0"]
    assert "width 0.3000" in reasons["wide_0"] and "width 0.0000" in reasons["neg_0"]
    assert "list of strings" in reasons["notlist.pkl"]
    assert [os.path.basename(p.file) for p in ds.name_problems()] == ["weird-name.txt"]


def test_mask_length_must_match_point_count(tmp_path):
    scene = _tiny_scene()
    write_points(tmp_path, "s", scene.points)
    write_mask(tmp_path, "s", 0, np.ones(31, np.uint8))
    with pytest.raises(DatasetError, match=r"s_0\.npy: mask has 31 entries but the point cloud has 32 points"):
        Dataset(tmp_path).load_scene("s")


def test_zip_traversal_and_links_outside_the_root_are_refused(tmp_path):
    secret = tmp_path / "secret.npy"
    np.save(secret, np.zeros((4, 6)))
    root = tmp_path / "ds"
    (root / "pc").mkdir(parents=True)
    os.symlink(secret, root / "pc" / "leak.npy")
    with zipfile.ZipFile(root / "grasp_prompt.zip", "w") as zf:
        zf.writestr("../../evil.pkl", dumps(["x"]))
        zf.writestr("grasp_prompt/ok.pkl", dumps(["Grasp the cup"]))
    ds = Dataset(root)
    assert any("outside its folder" in p.reason for p in ds.name_problems())
    assert ds.load_prompts("ok") == ["Grasp the cup"]
    with pytest.raises(DatasetError, match="outside the dataset root"):
        ds.load_points("leak")


def test_zip_bomb_member_is_refused(tmp_path):
    root = tmp_path / "ds"
    root.mkdir()
    with zipfile.ZipFile(root / "pc.zip", "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("pc/bomb.npy", b"\0" * (64 << 20))
    with pytest.raises(DatasetError, match="zip bomb"):
        Dataset(root).load_points("bomb")


def test_not_a_dataset_and_unknown_scene(tmp_path):
    with pytest.raises(DatasetError, match="not a Grasp-Anything-6D dataset"):
        Dataset(tmp_path)
    with pytest.raises(DatasetError, match="not a folder"):
        Dataset(tmp_path / "missing")
    write_prompts(tmp_path, "a", ["x"])
    with pytest.raises(LGrasp6DError, match="unknown scene 'b'"):
        Dataset(tmp_path).load_scene("b")


def test_writers_refuse_invalid_data(tmp_path):
    with pytest.raises(DatasetError, match="shape"):
        write_points(tmp_path, "s", np.zeros((10, 3)))
    with pytest.raises(DatasetError, match="width"):
        write_grasps(tmp_path, "s", 0, np.eye(4)[None], np.array([0.25]))
    with pytest.raises(LGrasp6DError, match="invalid scene id"):
        write_prompts(tmp_path, "../x", ["a"])
    with pytest.raises(LGrasp6DError, match="invalid scene id"):
        write_points(tmp_path, "scene_3", np.zeros((4, 6)))  # would read back as object 3 of "scene"
    assert not (tmp_path / "grasp").exists() or not list((tmp_path / "grasp").iterdir())


def _labels_only(tmp_path, clouds_rel: str | None):
    """Two clouds in one root, labels of one of them in another (the data/real-dev layout)."""
    clouds, labels = tmp_path / "clouds", tmp_path / "labels"
    pts = np.random.default_rng(0).uniform(0.1, 1.0, (64, 6))
    write_points(clouds, "a", pts)
    write_points(clouds, "b", pts[::-1].copy())
    write_mask(labels, "a", 0, (pts[:, 0] > 0.5).astype(np.uint8))
    write_prompts(labels, "a", ["Grasp the thing"])
    if clouds_rel is not None:
        (labels / "labels.json").write_text(f'{{"clouds": "{clouds_rel}"}}')
    return clouds, labels, pts


def test_labels_only_folder_reads_its_clouds_from_the_manifest(tmp_path):
    clouds, labels, pts = _labels_only(tmp_path, "../clouds")
    ds = Dataset(labels)
    assert ds.scene_ids() == ["a"], "only the labelled cloud is a scene of the labelled set"
    assert np.array_equal(ds.load_points("a"), pts)
    assert ds.load_prompts("a") == ["Grasp the thing"] and ds.load_mask("a", 0).sum() == (pts[:, 0] > 0.5).sum()
    assert Dataset(labels, clouds=clouds).scene_ids() == ["a"]


def test_labels_only_folder_without_its_clouds_says_where_they_should_be(tmp_path):
    _, labels, _ = _labels_only(tmp_path, "../nowhere")
    with pytest.raises(DatasetError, match="--clouds"):
        Dataset(labels)
    clouds, labels2, _ = _labels_only(tmp_path / "x", None)
    assert Dataset(labels2).files("a").pc is None, "no manifest, no clouds: a partial scene as before"
    assert Dataset(labels2, clouds=clouds).files("a").pc is not None
