"""The real evaluation set: labels in data/real-dev, clouds read from ../shared (skipped when absent)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from app.cli import main
from model.errors import DatasetError
from model.evaluation.evaluate import final_noun
from model.io.ga6d_io import Dataset

REAL_DEV = Path(__file__).resolve().parents[1] / "data" / "real-dev"


def test_only_labels_are_kept_in_the_repository():
    kinds = {p.name for p in REAL_DEV.iterdir()}
    assert {"pc_mask", "grasp_prompt", "labels.json", "boxes.json"} <= kinds and "pc" not in kinds
    manifest = json.loads((REAL_DEV / "labels.json").read_text())
    assert manifest["clouds"].endswith("shared/fixtures/grasp-anything-6d")
    boxes = {k: v for k, v in json.loads((REAL_DEV / "boxes.json").read_text()).items() if not k.startswith("_")}
    assert len(manifest["scenes"]) == len(boxes), "every scene's labelling is recorded"
    assert all(entry["steps"] for entry in manifest["scenes"].values())


def test_the_set_loads_with_the_real_clouds(samples_root):
    ds = Dataset(REAL_DEV)
    ids = ds.scene_ids()
    assert len(ids) >= 20
    n_objects, nouns = 0, []
    for sid in ids:
        points, prompts = ds.load_points(sid), ds.load_prompts(sid)
        masks = [ds.load_mask(sid, i, len(points)) for i in range(len(prompts))]
        assert all(m is not None and m.any() for m in masks), f"{sid}: every prompt has a non-empty mask"
        assert not (np.sum(masks, 0) > 1).any(), f"{sid}: a point belongs to one object at most"
        n_objects += len(prompts)
        scene_nouns = [final_noun(p) for p in prompts]
        nouns.append(len(scene_nouns) != len(set(scene_nouns)))
    assert n_objects >= 50
    assert sum(nouns) >= 5, "same-category pairs are part of the set"
    assert Dataset(REAL_DEV, clouds=samples_root).scene_ids() == ids


def test_eval_runs_on_it_without_grasp_labels(samples_root, ckpt, capsys):
    rc = main(["eval", "--checkpoint", str(ckpt), "--data", str(REAL_DEV), "--split", "all", "--max-pairs", "2",
               "--n", "4", "--steps", "2", "--json"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert out["pairs"] == 2 and out["cr"] is None, "no CR without grasp labels"
    for key in ("target_rate", "confusion_rate", "success_rate"):
        for where in (out, out["raw"]):
            assert where[key] is not None and 0.0 <= where[key] <= 1.0, f"{key} = {where[key]}"


def test_eval_target_rate_is_the_share_of_grasps_holding_the_named_object(samples_root, capsys):
    """One value by hand: the first pair's delivered grasps (shipped model, ungrounded so that some hold the object and
    some do not), their closing volumes and the labelled mask."""
    from model.sampling.default_checkpoint import DEFAULT_CHECKPOINT
    from model.sampling.detector import Detector
    from model.evaluation.evaluate import eval_pairs
    from model.geometry.gripper import points_in_closing_volume
    from model.sampling.pipeline import Pipeline
    from model.sampling.plan import DetectRequest

    assert main(["eval", "--data", str(REAL_DEV), "--split", "all", "--max-pairs", "1", "--n", "16", "--steps", "10",
                 "--no-grounding", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    ds = Dataset(REAL_DEV)
    (pair,), _ = eval_pairs(ds, "all", max_pairs=1)
    points = ds.load_points(pair.scene_id)
    mask = ds.load_mask(pair.scene_id, pair.obj, len(points)).astype(bool)
    delivered = Pipeline(Detector.from_checkpoint(DEFAULT_CHECKPOINT)).run(points, DetectRequest(pair.prompt, n=16, steps=10,
                                                                                               ground=False))
    inside = points_in_closing_volume(points[:, :3].astype(float), delivered.poses, delivered.widths)
    holding = [bool(inside[k, mask].any()) for k in range(len(delivered.widths))]
    assert 0 < sum(holding) < len(holding), "a pair where some grasps hold the object and some do not (seed 0)"
    assert out["target_rate"] == pytest.approx(sum(holding) / len(holding), abs=1e-9)


def test_without_the_clouds_the_error_says_where_they_should_be(tmp_path):
    copy = tmp_path / "real-dev"
    copy.mkdir()
    (copy / "labels.json").write_text((REAL_DEV / "labels.json").read_text())
    (copy / "grasp_prompt").mkdir()
    with pytest.raises(DatasetError, match="--clouds"):
        Dataset(copy)
