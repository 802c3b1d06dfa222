import os

import pytest
import torch

from model.io.checkpoint import FORMAT, CheckpointError, load_checkpoint, save_checkpoint


def _state():
    return torch.nn.Linear(3, 2).state_dict()


def test_round_trip_keeps_weights_config_encoder_and_step(tmp_path):
    state = _state()
    path = save_checkpoint(tmp_path / "run" / "ckpt.pt", state, {"dim": 384}, "minilm", step=12, extra={"loss": 0.5})
    back = load_checkpoint(path, text_encoder="minilm")
    assert back["format"] == FORMAT and back["config"] == {"dim": 384} and back["step"] == 12
    assert back["extra"] == {"loss": 0.5}
    for key in state:
        assert torch.equal(back["model"][key], state[key])
    assert [p.name for p in path.parent.iterdir()] == ["ckpt.pt"]  # no temp files left


def test_wrong_encoder_corrupt_missing_and_foreign_files_are_clear_errors(tmp_path):
    path = save_checkpoint(tmp_path / "c.pt", _state(), {}, "minilm")
    with pytest.raises(CheckpointError, match="trained with text encoder 'minilm', but 'clip'"):
        load_checkpoint(path, text_encoder="clip")
    corrupt = tmp_path / "corrupt.pt"
    corrupt.write_bytes(path.read_bytes()[:100])
    with pytest.raises(CheckpointError, match="not a readable checkpoint"):
        load_checkpoint(corrupt)
    with pytest.raises(CheckpointError, match="not found"):
        load_checkpoint(tmp_path / "missing.pt")
    foreign = tmp_path / "foreign.pt"
    torch.save({"state_dict": _state()}, foreign)
    with pytest.raises(CheckpointError, match="convert-checkpoint"):
        load_checkpoint(foreign)
    old = tmp_path / "old.pt"
    torch.save({"format": "lgrasp6d-checkpoint/0", "config": {}, "text_encoder": "minilm", "model": {}, "step": 0}, old)
    with pytest.raises(CheckpointError, match="format 'lgrasp6d-checkpoint/0'"):
        load_checkpoint(old)


def test_a_checkpoint_carrying_code_is_refused_and_nothing_runs(tmp_path):
    marker = tmp_path / "ran"

    class Payload:
        def __reduce__(self):
            return (os.system, (f"touch {marker}",))

    evil = tmp_path / "evil.pt"
    torch.save({"format": FORMAT, "x": Payload()}, evil)
    with pytest.raises(CheckpointError, match="not a readable checkpoint"):
        load_checkpoint(evil)
    assert not marker.exists()
