"""The Grasp-Anything-6D-style generator: the dataset's recipe end to end, deterministic, grasps that pass our filters."""

from __future__ import annotations

import numpy as np
import pytest

from annotate.synth.ga6d_style import MonoDepth, monocular_depth
from model.geometry.collider import SceneCollider
from annotate.lift.lift_convention import FOV_DEG
from annotate.synth.render import TABLE_LABEL
from annotate.synth.synth import generate_scene
from app.cli import main
from model.io.ga6d_io import Dataset
from model.geometry.gripper import points_in_closing_volume

SEED, N_SCENES = 5, 2


@pytest.fixture(scope="module")
def ga6d_root(tmp_path_factory):
    out = tmp_path_factory.mktemp("ga6d")
    assert main(["synth", "--out", str(out), "--scenes", str(N_SCENES), "--seed", str(SEED), "--style", "ga6d", "--quiet"]) == 0
    return out


def _files(root) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def test_same_bytes_for_any_worker_count(ga6d_root, tmp_path):
    out = tmp_path / "w2"
    assert main(["synth", "--out", str(out), "--scenes", str(N_SCENES), "--seed", str(SEED), "--style", "ga6d", "--workers", "2", "--quiet"]) == 0
    assert _files(out) == _files(ga6d_root)
    assert {p.split("/")[0] for p in _files(out)} == {"pc", "pc_mask", "grasp", "grasp_prompt"}


def test_ids_and_layouts_differ_from_the_tabletop_style():
    ga6d, tabletop = generate_scene(SEED, 0, style="ga6d"), generate_scene(SEED, 0)
    assert ga6d.id == f"ga6d-{SEED}-000000" and tabletop.id == f"synth-{SEED}-000000"
    assert ga6d.points.shape == tabletop.points.shape == (8192, 6)
    assert not np.allclose(ga6d.points[:, :3], tabletop.points[:, :3])


def test_the_full_frame_is_lifted_through_the_paper_camera(ga6d_root):
    ds = Dataset(ga6d_root)
    f = 0.5 / np.tan(np.radians(FOV_DEG / 2))
    for sid in ds.scene_ids():
        xyz = ds.load_points(sid)[:, :3]
        u, v = xyz[:, 0] / xyz[:, 2] * f + 0.5, xyz[:, 1] / xyz[:, 2] * f + 0.5
        assert u.min() < 0.01 and u.max() > 0.99 and v.min() < 0.01 and v.max() > 0.99, "points cover the whole image"
        counts, _, _ = np.histogram2d(u, v, bins=4, range=[[0, 1], [0, 1]])
        assert counts.min() > 0.5 * counts.mean(), "no part of the frame is left out (the tabletop style drops none either)"


def test_lifted_grasps_pass_the_project_filters(ga6d_root):
    ds = Dataset(ga6d_root)
    checked = 0
    for sid in ds.scene_ids():
        points = ds.load_points(sid)
        collider = SceneCollider(points)
        for i in sorted(ds.files(sid).grasps):
            g = ds.load_grasps(sid, i)
            mask = ds.load_mask(sid, i).astype(bool)
            assert len(g.widths) >= 10
            assert not collider.collides(g.poses, g.widths).any(), f"{sid}_{i}: a lifted grasp collides"
            assert points_in_closing_volume(points[:, :3], g.poses, g.widths)[:, mask].any(1).all(), f"{sid}_{i}: a grasp misses"
            checked += len(g.widths)
    assert checked > 50


def test_monocular_depth_blurs_edges_and_compresses_relief():
    """A 5 cm box on a 0.6 m plane: the estimate keeps a smaller, smoothed bump, and stays positive."""
    depth = np.full((96, 96), 0.6, np.float32)
    labels = np.full((96, 96), TABLE_LABEL)
    depth[32:64, 32:64], labels[32:64, 32:64] = 0.55, 0
    mono = MonoDepth(depth=(0.6, 0.6), tilt=(0.0, 0.0), relief=(0.5, 0.5), edge_blur=(3.0, 3.0), scale_error=(0.0, 0.0))
    out = monocular_depth(depth, labels, np.random.default_rng(0), mono)
    assert (out > 0).all() and out.dtype == np.float32
    height = (0.6 - out[48, 48]) / 0.6
    assert 0.3 * (0.05 / 0.6) < height < 0.6 * (0.05 / 0.6), "relief compressed by about the drawn factor"
    step = np.abs(np.diff(out[48, 20:44]))
    assert step.max() < 0.5 * (0.6 - out[48, 48]), "the edge became a ramp over several pixels"
    assert np.allclose(out[5, 5], 0.6, atol=1e-4), "the background plane sits at the drawn depth"


def test_same_generator_same_estimate():
    depth = np.random.default_rng(1).uniform(0.5, 0.7, (64, 64)).astype(np.float32)
    labels = np.full((64, 64), TABLE_LABEL)
    a = monocular_depth(depth, labels, np.random.default_rng(3))
    b = monocular_depth(depth, labels, np.random.default_rng(3))
    assert np.array_equal(a, b)


def test_statistics_fall_inside_the_real_clouds_spread(ga6d_root, samples_root):
    """Each statistic that tells the sources apart (docs/cloud-stats.md) lands within the real fixtures' min-max."""
    from annotate.labels.cloud_stats import STATS, cloud_stats, folder_stats, summarise

    real = summarise(folder_stats(samples_root))
    ds = Dataset(ga6d_root)
    for sid in ds.scene_ids():
        stats = cloud_stats(ds.load_points(sid))
        outside = {k: round(stats[k], 4) for k in STATS if not real[k][0] <= stats[k] <= real[k][2]}
        assert not outside, f"{sid}: outside the real clouds' range: {outside} (real: { {k: real[k] for k in outside} })"
    tabletop = cloud_stats(generate_scene(SEED, 0).points)
    assert any(not real[k][0] <= tabletop[k] <= real[k][2] for k in STATS), "the check tells the tabletop style apart"
