"""Planted label errors: the asked rate, recorded exactly, the same bytes for the same seed."""

import collections
from pathlib import Path

import numpy as np
import pytest

from annotate.lift import ga2d_io
from annotate.synth.label_noise import KINDS, TRUTH_FILE, chord, plant, read_truth
from app.cli import main
from model.errors import InputError


def _rects(n, rng):
    rows = np.zeros((n, 6), np.float32)
    rows[:, 0] = 1
    rows[:, 1:3] = rng.uniform(150, 250, (n, 2))
    rows[:, 3] = rng.uniform(20, 40, n)
    rows[:, 4] = 10
    rows[:, 5] = rng.uniform(-90, 90, n)
    return rows


def _masks():
    a = np.zeros((416, 416), bool)
    a[140:260, 190:210] = True  # a long bar: turning a grasp across it changes what it spans
    b = np.zeros((416, 416), bool)
    b[300:340, 50:120] = True
    return [a, b]


def test_plant_keeps_the_rate_and_records_every_changed_row():
    rng = np.random.default_rng(0)
    rects = [_rects(100, rng), _rects(100, rng)]
    total, planted_rows = 0, 0
    kinds = collections.Counter()
    for seed in range(20):
        noisy, planted = plant("s", rects, _masks(), 0.1, np.random.default_rng(seed))
        changed = {(i, int(r)) for i, (a, b) in enumerate(zip(rects, noisy)) for r in np.nonzero((a != b).any(1))[0]}
        assert changed == {(e.object, e.row) for e in planted}, "every changed row is recorded, and only those"
        assert all(len(a) == len(b) for a, b in zip(rects, noisy)), "rows stay in place"
        total += 200
        planted_rows += len(planted)
        kinds.update(e.kind for e in planted)
    assert abs(planted_rows / total - 0.1) < 0.01
    assert set(kinds) == set(KINDS), "every kind is planted"


def test_each_kind_is_wrong_the_way_it_says():
    rng = np.random.default_rng(1)
    rects, masks = [_rects(200, rng), _rects(50, rng)], _masks()
    noisy, planted = plant("s", rects, masks, 0.5, np.random.default_rng(3))
    for e in planted:
        old, new = rects[e.object][e.row], noisy[e.object][e.row]
        if e.kind == "width_small":
            assert 0.2 <= new[3] / old[3] <= 0.45
        elif e.kind == "width_large":
            assert 2.0 <= new[3] / old[3] <= 3.0
        elif e.kind == "angle":
            turn = abs((new[5] - old[5] + 90) % 180 - 90)
            assert 30 - 1e-3 <= turn <= 90 + 1e-3
            a, b = chord(masks[e.object], old[1], old[2], old[5]), chord(masks[e.object], old[1], old[2], new[5])
            assert max(a / b, b / a) >= 1.3
        elif e.kind == "off_object":
            assert not masks[e.object][int(new[2]), int(new[1])]
        elif e.kind == "other_object":
            other = rects[1 - e.object]
            assert (np.abs(other[:, 1:] - new[1:]).max(1) < 1e-4).any()
        elif e.kind == "near_duplicate":
            own = np.delete(rects[e.object], e.row, 0)
            assert (np.abs(own[:, 1:3] - new[1:3]).max(1) <= 1.0 + 1e-4).any()


def test_zero_rate_changes_nothing_and_bad_rates_are_refused():
    rng = np.random.default_rng(2)
    rects = [_rects(30, rng)]
    noisy, planted = plant("s", rects, _masks()[:1], 0.0, rng)
    assert planted == [] and np.array_equal(noisy[0], rects[0])
    for bad in (-0.1, 1.0, 2):
        with pytest.raises(InputError, match="label-noise"):
            plant("s", rects, _masks()[:1], bad, rng)


def test_synth_plants_noise_only_in_the_2d_labels_and_repeats_its_bytes(tmp_path, noisy_root, capsys):
    clean, again = tmp_path / "clean", tmp_path / "again"
    assert main(["synth", "--out", str(clean), "--scenes", "2", "--seed", "9", "--grasp-anything-2d", "--quiet"]) == 0
    assert main(["synth", "--out", str(again), "--scenes", "2", "--seed", "9", "--grasp-anything-2d",
                 "--label-noise", "0.2", "--quiet"]) == 0
    files = lambda root: {p.relative_to(root): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}  # noqa: E731
    assert files(again) == files(noisy_root), "same seed, same bytes"
    planted = read_truth(noisy_root)
    assert planted and {e.kind for e in planted} <= set(KINDS)
    noisy_files, clean_files = files(noisy_root), files(clean)
    assert set(noisy_files) - set(clean_files) == {Path(TRUTH_FILE)}
    assert all(noisy_files[k] == v for k, v in clean_files.items() if k.parts[0] != "grasp_label_positive"), \
        "the 6-D data, images and masks stay clean"
    a, b = ga2d_io.GA2DDataset(clean), ga2d_io.GA2DDataset(noisy_root)
    recorded = {(e.scene, e.object, e.row) for e in planted}
    changed, rows = set(), 0
    for sid in a.scene_ids():
        for i in a.objects(sid):
            ra, rb = a.load_rects(sid, i), b.load_rects(sid, i)
            rows += len(ra)
            changed |= {(sid, i, int(r)) for r in np.nonzero((ra != rb).any(1))[0]}
    assert changed == recorded
    assert 0.15 < len(recorded) / rows < 0.25


def test_label_noise_needs_the_2d_layout(tmp_path, capsys):
    assert main(["synth", "--out", str(tmp_path / "x"), "--scenes", "1", "--label-noise", "0.1"]) != 0
    assert "--grasp-anything-2d" in capsys.readouterr().err


def test_planted_angle_errors_are_labels_the_generator_would_not_draw(noisy_root):
    from annotate.synth.label_noise import noise_rng
    from annotate.synth.synth import _label_rule, generate_scene

    planted = [e for e in read_truth(noisy_root) if e.kind == "angle"]
    assert planted
    ds = ga2d_io.GA2DDataset(noisy_root)
    for sid in sorted({e.scene for e in planted}):
        index = int(sid.rsplit("-", 1)[1])
        fits = _label_rule(generate_scene(9, index, True), noise_rng(9, index))
        for e in (e for e in planted if e.scene == sid):
            assert not fits(e.object, ds.load_rects(sid, e.object)[e.row]), e
