"""``app.render_grasps`` and ``lgrasp6d render``: picture size, marker geometry, status colours, one-line errors.

(Named test_render_grasps.py: tests/annotate/test_render.py exists and the suite has no
__init__.py files, so a second test_render.py would break collection.)
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from app import cli
from app.render_grasps import STATUS_STYLE, grasp_status, image_size, marker_segments, render_grasps, save_png
from model.errors import InputError
from model.io.ga6d_io import Dataset
from model.geometry.gripper import gripper_mesh

REPO = Path(__file__).resolve().parents[2]
SCENES = REPO / "scenes"
SCENE = "synth-0-000001"




@pytest.fixture(scope="module")
def scene():
    return Dataset(SCENES).load_scene(SCENE)


def test_marker_segments_lie_on_the_gripper_mesh(scene):
    g = scene.grasps[0]
    segs = marker_segments(g.poses[:3], g.widths[:3])
    assert segs.shape == (3, 4, 2, 3)
    for m in range(3):
        verts = gripper_mesh(g.widths[m], g.poses[m]).vertices
        for p in segs[m].reshape(-1, 3):  # every segment end is the centre vertex of a prism cap
            assert np.linalg.norm(verts - p, axis=1).min() < 1e-9


def test_render_pure_function(scene, tmp_path):
    g = scene.grasps[1]
    status = grasp_status(scene.points, g.poses[:10], g.widths[:10], scene.masks, 1)
    assert set(status) <= {"target", "target-collides", "other", "none"} and status.count("target") >= 8
    assert set(grasp_status(scene.points, g.poses[:10], g.widths[:10])) <= {"free", "collides"}
    img = render_grasps(scene.points, g.poses[:10], g.widths[:10], colours=[STATUS_STYLE[s][0] for s in status], title="t", legend=[((0, 255, 0), "ok")])
    assert img.size == image_size() and img.mode == "RGB"
    bare = render_grasps(scene.points)
    assert np.abs(np.asarray(img, int) - np.asarray(bare, int)).sum() > 0  # the markers were drawn
    out = save_png(img, tmp_path / "a.png")
    with Image.open(out) as back:
        assert back.size == image_size()
    with pytest.raises(InputError):
        render_grasps(scene.points, g.poses[:2], g.widths[:3])
    with pytest.raises(InputError):
        render_grasps(np.full((5, 6), np.nan))


def test_cli_gt_and_detected(ckpt, tmp_path, capsys):
    out = tmp_path / "gt.png"
    assert cli.main(["render", "--data", str(SCENES), "--scene", SCENE, "--out", str(out), "--gt", "--n", "5"]) == 0
    assert "15 grasps drawn" in capsys.readouterr().out
    with Image.open(out) as img:
        assert img.size == image_size()
    out2 = tmp_path / "det.png"
    argv = ["render", "--data", str(SCENES), "--scene", SCENE, "--out", str(out2), "--checkpoint", str(ckpt), "--prompt", "Take the blue mug", "--n", "6", "--steps", "2"]
    assert cli.main(argv) == 0
    printed = capsys.readouterr().out
    assert "6 grasps" in printed and "on target" in printed  # the prompt is the scene's object 1: target colouring
    with Image.open(out2) as img:
        assert img.size == image_size()


def _error(capsys, argv) -> str:
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and err.startswith("lgrasp6d render: error:")
    return err


def test_bad_input_exits_2(ckpt, tmp_path, capsys):
    base = ["render", "--data", str(SCENES), "--out", str(tmp_path / "x.png")]
    assert "unknown scene 'nope'" in _error(capsys, [*base, "--scene", "nope", "--gt"])
    assert "exactly one of --prompt" in _error(capsys, [*base, "--scene", SCENE])
    assert "no mask for object 7" in _error(capsys, [*base, "--scene", SCENE, "--prompt", "x", "--target", "7", "--checkpoint", str(ckpt)])
    pc_only = tmp_path / "data" / "pc"
    pc_only.mkdir(parents=True)
    np.save(pc_only / "s.npy", Dataset(SCENES).load_points(SCENE))
    assert "no ground-truth grasps" in _error(capsys, ["render", "--data", str(pc_only.parent), "--scene", "s", "--out", str(tmp_path / "y.png"), "--gt"])
    assert not (tmp_path / "x.png").exists()
