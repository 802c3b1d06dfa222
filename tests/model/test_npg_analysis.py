"""Negative-guidance analysis: paired sampling, landing counts, the joint t-SNE and the two-panel figure."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from app import cli
from app.commands.analyze_npg import PANEL_PX, draw_figure, figure_size_px
from model.detector import Detector
from model.errors import LGrasp6DError
from model.ga6d_io import Dataset
from model.metrics import confusion_rate, target_rate
from model.npg_analysis import SETTINGS, embed_tsne, format_counts, landing_counts, sample_npg_sets

REPO = Path(__file__).resolve().parents[2]
SCENES = REPO / "scenes"
SCENE = "synth-0-000001"  # three prompted objects with masks
N = 20




@pytest.fixture(scope="module")
def analysis(ckpt, tmp_path_factory):
    scene = Dataset(SCENES).load_scene(SCENE)
    det = Detector.from_checkpoint(ckpt, device="cpu")
    return scene, sample_npg_sets(det, scene.points, scene.prompts, scene.masks, scene=SCENE, n=N, steps=2, seed=3)


def test_counts_are_consistent_with_the_metrics(analysis):
    scene, result = analysis
    stacked_masks = np.stack([scene.masks[i] for i in sorted(scene.masks)])
    assert [o.prompt for o in result.objects] == scene.prompts
    for o in result.objects:
        for name in SETTINGS:
            c = o.counts[name]
            assert c["target"] + c["other"] + c["none"] == N and min(c.values()) >= 0
            assert o.vectors[name].shape == (N, 7)
            poses, widths = o.poses[name], o.widths[name]
            assert c == landing_counts(scene.points, scene.masks, o.index, poses, widths)
            assert c["target"] == round(target_rate(scene.points, scene.masks[o.index], poses, widths) * N)
            assert c["other"] == round(confusion_rate(scene.points, stacked_masks, o.index, poses, widths) * N)
        assert not np.allclose(o.vectors["with NPG"], o.vectors["without NPG"])  # the guidance changed something
    table = format_counts(result)
    assert all(o.prompt[:30] in table for o in result.objects)


def test_landing_counts_on_ground_truth():
    scene = Dataset(SCENES).load_scene(SCENE)
    g = scene.grasps[0]
    c = landing_counts(scene.points, scene.masks, 0, g.poses, g.widths)
    assert sum(c.values()) == len(g.widths) and c["target"] / len(g.widths) > 0.9  # the labels close on their object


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
