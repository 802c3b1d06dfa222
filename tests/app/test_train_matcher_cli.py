"""``lgrasp6d train-matcher``, then every command grounds with it: ``sample --json`` and ``eval --absent-prompts``."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from app.cli import main
from model.sampling.detector import Detector
from model.sampling.pipeline import Pipeline

REPO = Path(__file__).resolve().parents[2]
SCENES = REPO / "scenes"
KEYS = {"found", "confidence", "object_points", "alternatives", "source"}


@pytest.fixture(scope="module")
def grounded(ckpt, tmp_path_factory):
    out = tmp_path_factory.mktemp("matcher") / "grounded.pt"
    assert main(["train-matcher", "--checkpoint", str(ckpt), "--data", str(SCENES), "--epochs", "60", "--out", str(out),
                 "--cache", str(out.parent / "cache")]) == 0
    return out


def test_the_checkpoint_carries_the_matcher_and_the_grasp_model_unchanged(grounded, ckpt):
    det = Detector.from_checkpoint(grounded)
    assert det.grounding is not None and det.grounding.info["scenes"] == 12
    base = Detector.from_checkpoint(ckpt)
    assert base.grounding is None and Pipeline(base).grounder is None
    assert all((a == b).all() for a, b in zip(det.net.state_dict().values(), base.net.state_dict().values()))


def test_sample_json_reports_grounding(grounded, capsys):
    capsys.readouterr()
    argv = ["sample", "--checkpoint", str(grounded), "--data", str(SCENES), "--scene", "synth-0-000000",
            "--prompt", "Get the orange book", "--n", "4", "--steps", "2", "--json"]
    assert main(argv) == 0
    g = json.loads(capsys.readouterr().out)["grounding"]
    assert set(g) == KEYS and 0.0 <= g["confidence"] <= 1.0 and g["object_points"] > 0
    assert main([*argv[:-1], "--no-grounding", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["grounding"] is None


def test_eval_reports_grounding_per_pair_and_abstention_on_absent_prompts(grounded, capsys, tmp_path):
    capsys.readouterr()
    argv = ["eval", "--checkpoint", str(grounded), "--data", str(SCENES), "--split", "all", "--n", "4", "--steps", "2",
            "--max-pairs", "8", "--absent-prompts", "2", "--json"]
    assert main(argv) == 0
    a = json.loads(capsys.readouterr().out)["abstention"]
    assert a["present"] == 8 and a["absent"] >= 4
    for key in ("present_correct", "present_flagged", "absent_flagged"):
        assert 0.0 <= a[key] <= 1.0
    assert a["present_correct"] >= 0.5, "on scenes it was trained on, the matcher finds most named objects"
    lines = tmp_path / "pairs.jsonl"
    assert main([*argv[:-1], "--per-pair", str(lines)]) == 0
    assert "grounding: 8 present prompts, correct" in capsys.readouterr().out
    rows = [json.loads(line) for line in lines.read_text().splitlines()]
    assert len(rows) == 8 + a["absent"] and all(set(r["grounding"]) >= KEYS | {"iou", "correct"} for r in rows[:8])
    assert all(r["absent"] and set(r) >= KEYS for r in rows[8:])
    assert main([*argv[:-1], "--absent-prompts", "-1"]) == 2
