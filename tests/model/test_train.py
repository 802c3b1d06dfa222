import json

import pytest

from model.checkpoint import load_checkpoint
from model.errors import LGrasp6DError
from model.train import TrainConfig, train

SCENES = pytest.importorskip("pathlib").Path(__file__).resolve().parents[2] / "scenes"


def _cfg(out, steps):
    return TrainConfig(data=str(SCENES), out=str(out), max_steps=steps, batch_scenes=1, grasps_per_scene=4,
                       checkpoint_every=2, log_every=1, max_scenes=2, split="all")


def test_short_run_writes_checkpoint_log_and_plot_then_resumes(tmp_path):
    path = train(_cfg(tmp_path, 2), progress=False)
    first = load_checkpoint(path, text_encoder="minilm")
    assert first["step"] == 2 and first["config"]["dim"] == 384 and first["config"]["width"] == "normalized"
    assert (tmp_path / "loss.png").stat().st_size > 1000
    train(_cfg(tmp_path, 3), resume=True, progress=False)
    rows = [json.loads(line) for line in (tmp_path / "log.jsonl").read_text().splitlines()]
    assert [r["step"] for r in rows] == [1, 2, 3]
    assert all(r["loss"] > 0 for r in rows)
    assert load_checkpoint(path)["step"] == 3


def test_resume_without_checkpoint_and_bad_sizes_are_clear_errors(tmp_path):
    with pytest.raises(LGrasp6DError, match="no checkpoint"):
        train(_cfg(tmp_path, 1), resume=True, progress=False)
    cfg = _cfg(tmp_path, 0)
    with pytest.raises(LGrasp6DError, match="at least 1"):
        train(cfg, progress=False)
