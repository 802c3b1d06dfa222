"""Planted 6-D label errors in a Grasp-Anything-6D folder: each kind is wrong the way it says, the truth is kept, same seed same bytes."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from annotate.review.plant_noise import KINDS, corrupt, plant_dataset, read_truth, scene_rng
from app.cli import main
from model.geometry.gripper import needed_widths, points_in_closing_volume
from model.io.ga6d_io import Dataset


@pytest.fixture(scope="module")
def ga6d_root(tmp_path_factory) -> Path:
    """4 ga6d-style scenes (seed 5): clouds, masks, prompts and 6-D grasps, the layout of Grasp-Anything-6D."""
    out = tmp_path_factory.mktemp("ga6d") / "set"
    assert main(["synth", "--style", "ga6d", "--out", str(out), "--scenes", "4", "--seed", "5", "--quiet"]) == 0
    return out


def _files(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def test_same_seed_same_bytes_and_the_source_untouched(ga6d_root, tmp_path):
    before = _files(ga6d_root)
    a = plant_dataset(ga6d_root, tmp_path / "a", 0.1, seed=3)
    b = plant_dataset(ga6d_root, tmp_path / "b", 0.1, seed=3)
    assert _files(tmp_path / "a") == _files(tmp_path / "b") and a.planted == b.planted
    assert _files(ga6d_root) == before, "the source dataset is never changed"
    c = plant_dataset(ga6d_root, tmp_path / "c", 0.1, seed=4)
    assert c.planted != a.planted
    truth = read_truth(tmp_path / "a")
    assert truth == sorted(a.planted, key=lambda p: (p.scene, p.object, p.grasp))
    assert 0.07 * a.grasps <= len(truth) <= 0.13 * a.grasps, "about the asked share of grasps is planted"
    # only planted grasps differ from the source; everything but grasp files is copied byte for byte
    src, out = Dataset(ga6d_root), Dataset(tmp_path / "a")
    planted = {(p.scene, p.object, p.grasp) for p in truth}
    for sid in src.scene_ids():
        np.testing.assert_array_equal(src.load_points(sid), out.load_points(sid))
        for obj in src.files(sid).grasps:
            g0, g1 = src.load_grasps(sid, obj), out.load_grasps(sid, obj)
            changed = {k for k in range(len(g0.widths)) if not (np.allclose(g0.poses[k], g1.poses[k]) and g0.widths[k] == g1.widths[k])}
            assert changed <= {k for (s, o, k) in planted if s == sid and o == obj}
    assert {p.kind for p in truth} <= set(KINDS)


def _one_object(ga6d_root):
    ds = Dataset(ga6d_root)
    sid = ds.scene_ids()[0]
    pts = ds.load_points(sid)
    obj = sorted(ds.files(sid).grasps)[0]
    g = ds.load_grasps(sid, obj)
    own = pts[ds.load_mask(sid, obj, len(pts)), :3]
    others = [(ds.load_grasps(sid, o).poses, ds.load_grasps(sid, o).widths) for o in ds.files(sid).grasps if o != obj]
    return g, own, others


def test_each_kind_is_wrong_the_way_it_says(ga6d_root):
    g, own, others = _one_object(ga6d_root)
    rng = scene_rng(0, "x")
    held = points_in_closing_volume(own, g.poses, g.widths).sum(1)
    k = int(np.argmax(held))
    off = corrupt("off_object", k, g.poses, g.widths, others, own, rng)
    assert off is not None and points_in_closing_volume(own, off[0][None], np.array([off[1]])).sum() < 0.2 * held[k]
    flipped, _ = corrupt("approach_flipped", k, g.poses, g.widths, others, own, rng)
    np.testing.assert_allclose(flipped[:3, 2], -g.poses[k, :3, 2], atol=1e-12)
    np.testing.assert_allclose(flipped[:3, 3] + 0.155 * flipped[:3, 2], g.poses[k, :3, 3] + 0.155 * g.poses[k, :3, 2], atol=1e-12)
    assert corrupt("width_small", k, g.poses, g.widths, others, own, rng)[1] <= 0.45 * g.widths[k]
    dup_pose, dup_w = corrupt("near_duplicate", k, g.poses, g.widths, others, own, rng)
    assert dup_w in set(np.delete(g.widths, k)), "a near-duplicate copies another label's width"
    other_pose, _ = corrupt("other_object", k, g.poses, g.widths, others, own, rng)
    assert any(np.allclose(other_pose, p) for ps, _ in others for p in ps)
    turned = corrupt("turned", k, g.poses, g.widths, others, own, rng)
    if turned is not None:  # a round part may have no turn that changes the span
        a, b = needed_widths(own, g.poses[k][None])[0], needed_widths(own, turned[0][None])[0]
        assert max(a / b, b / a) >= 1.3
    assert corrupt("other_object", k, g.poses, g.widths, [], own, rng) is None, "no other object: nothing to copy"


def test_an_unreadable_grasp_file_is_copied_and_reported(ga6d_root, tmp_path):
    src = tmp_path / "src"
    shutil.copytree(ga6d_root, src)
    victim = sorted((src / "grasp").iterdir())[0]
    victim.write_bytes(victim.read_bytes()[:40])  # truncated, as real downloads are
    report = plant_dataset(src, tmp_path / "out", 0.2, seed=1)
    assert any(victim.name in p["file"] and "copied unchanged" in p["reason"] for p in report.problems)
    assert (tmp_path / "out" / "grasp" / victim.name).read_bytes() == victim.read_bytes()
    assert not any(p.scene + "_" + str(p.object) == victim.name for p in report.planted)


def test_the_command_and_its_errors(ga6d_root, tmp_path, capsys):
    assert main(["plant-noise", str(ga6d_root), "--out", str(tmp_path / "o"), "--rate", "0.1", "--seed", "2", "--json"]) == 0
    assert '"planted"' in capsys.readouterr().out
    assert main(["plant-noise", str(ga6d_root), "--out", str(ga6d_root), "--rate", "0.1"]) == 2
    assert "another folder" in capsys.readouterr().err
    assert main(["plant-noise", str(ga6d_root), "--out", str(tmp_path / "p"), "--rate", "1.5"]) == 2
