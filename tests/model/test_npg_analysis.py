"""Negative-guidance analysis: paired sampling, landing counts, the joint t-SNE and the two-panel figure."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from app import cli
from app.commands.analyze_npg import PANEL_PX, draw_figure, figure_size_px
from model.sampling.detector import Detector
from model.errors import LGrasp6DError
from model.io.ga6d_io import Dataset
from model.evaluation.npg_analysis import SETTINGS, embed_tsne, format_counts, landing_counts, sample_npg_sets

REPO = Path(__file__).resolve().parents[2]
SCENES = REPO / "scenes"
SCENE = "synth-0-000001"  # three prompted objects with masks
N = 20


def _count_landings_by_hand(points, masks, target, poses, widths):
    """The landing counts from the gripper's closing box alone, one grasp at a time (no model.geometry.gripper/metrics code).

    The box between the fingers in the grasp frame: |x| < 0.071 * width / 0.140, |y| < 0.01, 0.1155 < z < 0.196.
    """
    xyz = np.asarray(points, float)[:, :3]
    others = np.zeros(len(xyz), bool)
    for j, m in masks.items():
        if j != target:
            others |= np.asarray(m, bool)
    counts = {"target": 0, "other": 0, "none": 0}
    for pose, width in zip(poses, widths):
        local = (xyz - pose[:3, 3]) @ pose[:3, :3]  # R^T (p - t)
        held = ((np.abs(local[:, 0]) < 0.071 * width / 0.140) & (np.abs(local[:, 1]) < 0.01)
                & (local[:, 2] > 0.1155) & (local[:, 2] < 0.196))
        if held[np.asarray(masks[target], bool)].any():
            counts["target"] += 1
        elif held[others].any():
            counts["other"] += 1
        else:
            counts["none"] += 1
    return counts


@pytest.fixture(scope="module")
def analysis(ckpt, tmp_path_factory):
    scene = Dataset(SCENES).load_scene(SCENE)
    det = Detector.from_checkpoint(ckpt, device="cpu")
    return scene, sample_npg_sets(det, scene.points, scene.prompts, scene.masks, scene=SCENE, n=N, steps=2, seed=3)


def test_counts_match_an_independent_count_of_the_sampled_grasps(analysis):
    scene, result = analysis
    assert [o.prompt for o in result.objects] == scene.prompts
    for o in result.objects:
        for name in SETTINGS:
            c = o.counts[name]
            assert c["target"] + c["other"] + c["none"] == N and min(c.values()) >= 0
            assert o.vectors[name].shape == (N, 7)
            assert c == _count_landings_by_hand(scene.points, scene.masks, o.index, o.poses[name], o.widths[name]), (o.prompt, name)
        assert not np.allclose(o.vectors["with NPG"], o.vectors["without NPG"])  # the guidance changed something
    table = format_counts(result)
    assert all(o.prompt[:30] in table for o in result.objects)


def _pose(x=0.0, z=0.0, flip=False):
    """A grasp frame at (x, 0, z); ``flip``: turned 180 degrees about x (approach along -z)."""
    T = np.eye(4)
    if flip:
        T[:3, :3] = np.diag([1.0, -1.0, -1.0])
    T[0, 3], T[2, 3] = x, z
    return T


def test_landing_counts_on_hand_placed_grasps():
    # object 0: p0; object 1: p1 (next to p0) and p2; p3 belongs to no object
    points = np.array([[0.0, 0.0, 0.15], [0.05, 0.0, 0.15], [1.0, 0.0, 0.15], [2.0, 0.0, 0.15]])
    masks = {0: np.array([True, False, False, False]), 1: np.array([False, True, True, False])}
    poses = np.stack([
        _pose(0.0),                    # holds p0 and p1
        _pose(1.0),                    # holds p2
        _pose(2.0),                    # holds p3 (no object)
        _pose(0.05),                   # 0.04 wide: half span 0.0203 holds p1, not p0 0.05 away
        _pose(3.0),                    # holds nothing
        _pose(0.0, z=0.30, flip=True),  # from above: p0 and p1 at local z 0.15
        _pose(0.0, z=0.05),            # p0 and p1 at local z 0.10, below the finger box
    ])
    widths = np.array([0.14, 0.14, 0.14, 0.04, 0.14, 0.03, 0.14])  # the flipped one is 0.03 wide: p0 only
    assert landing_counts(points, masks, 0, poses, widths) == {"target": 2, "other": 2, "none": 3}
    assert landing_counts(points, masks, 1, poses, widths) == {"target": 3, "other": 1, "none": 3}


def test_landing_counts_on_ground_truth():
    scene = Dataset(SCENES).load_scene(SCENE)
    g = scene.grasps[0]
    c = landing_counts(scene.points, scene.masks, 0, g.poses, g.widths)
    assert sum(c.values()) == len(g.widths) and c["target"] / len(g.widths) > 0.9  # the labels close on their object
    assert c == _count_landings_by_hand(scene.points, scene.masks, 0, g.poses, g.widths)
    c1 = landing_counts(scene.points, scene.masks, 1, g.poses, g.widths)  # object 0's labels, scored against object 1
    assert c1["other"] / len(g.widths) > 0.9 and c1 == _count_landings_by_hand(scene.points, scene.masks, 1, g.poses, g.widths)


def test_joint_embedding_and_two_panel_figure(analysis, tmp_path):
    _, result = analysis
    emb = embed_tsne(result)
    assert emb.shape == (2 * len(result.objects) * N, 2) and np.isfinite(emb).all()
    out = draw_figure(result, tmp_path / "npg.png")
    with Image.open(out) as img:
        assert img.size == figure_size_px(len(result.objects))
        assert img.size[0] == 2 * PANEL_PX
    assert not list(tmp_path.glob(".*.tmp"))  # atomic write left no temp file behind


def test_cli_json_and_png(ckpt, tmp_path, capsys):
    out = tmp_path / "fig.png"
    argv = ["analyze-npg", "--checkpoint", str(ckpt), "--data", str(SCENES), "--scene", SCENE, "--out", str(out), "--n", "8", "--steps", "2", "--json"]
    assert cli.main(argv) == 0
    printed = json.loads(capsys.readouterr().out)
    assert len(printed["objects"]) == 3
    for o in printed["objects"]:
        assert set(o["counts"]) == set(SETTINGS) and all(sum(c.values()) == 8 for c in o["counts"].values())
    with Image.open(out) as img:
        assert img.size == figure_size_px(3)


def test_bad_input_is_one_line_exit_2(ckpt, tmp_path, capsys):
    base = ["analyze-npg", "--checkpoint", str(ckpt), "--data", str(SCENES), "--out", str(tmp_path / "f.png"), "--n", "4", "--steps", "2"]
    assert cli.main([*base, "--scene", "nope"]) == 2
    err = capsys.readouterr().err.strip()
    assert "unknown scene 'nope'" in err and "\n" not in err
    assert cli.main([*base, "--scene", SCENE, "--n", "1"]) == 2
    assert "--n must be >= 2" in capsys.readouterr().err
    pc_only = tmp_path / "data" / "pc"
    pc_only.mkdir(parents=True)
    np.save(pc_only / "s.npy", Dataset(SCENES).load_points(SCENE))
    argv = ["analyze-npg", "--checkpoint", str(ckpt), "--data", str(pc_only.parent), "--scene", "s", "--out", str(tmp_path / "g.png")]
    assert cli.main(argv) == 2
    assert "no prompts: name its objects with --prompt" in capsys.readouterr().err
    with pytest.raises(LGrasp6DError, match="no prompts"):
        sample_npg_sets(None, np.zeros((10, 6)), [], scene="s")
    assert not (tmp_path / "f.png").exists()
