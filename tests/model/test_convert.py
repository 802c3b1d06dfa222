"""The official-checkpoint converter on a state dict with exactly the reference's names and shapes."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from app.cli import main
from model.io.checkpoint import CheckpointError, load_checkpoint
from model.sampling.convert import CONFIG, convert_checkpoint, convert_state_dict
from model.sampling.diffusion import Schedule
from model.network.network import LGrasp6DNet

LISTING = Path(__file__).resolve().parents[3] / "shared" / "notes" / "reference-state-dict.txt"
DTYPES = {"float32": torch.float32, "float64": torch.float64, "int64": torch.int64}


@pytest.fixture(scope="module")
def reference_state() -> dict[str, torch.Tensor]:
    """Random tensors named and shaped as the listing says; the schedule buffers are the real schedule."""
    if not LISTING.is_file():
        pytest.skip(f"reference listing not found at {LISTING} (it lives in ../shared)")
    gen = torch.Generator().manual_seed(0)
    state = {}
    for line in LISTING.read_text().splitlines():
        parts = line.split("\t")
        if len(parts) != 3 or parts[2] not in DTYPES:
            continue
        name, shape, dtype = parts[0], tuple(int(x) for x in parts[1].strip("()").split(",") if x.strip()), DTYPES[parts[2]]
        if dtype == torch.int64:
            state[name] = torch.randint(0, 100, shape, generator=gen)
        else:
            state[name] = torch.randn(shape, generator=gen, dtype=dtype)
    for name, value in Schedule.linear(200, convention="reference").buffers().items():
        assert state[name].shape == value.shape
        state[name] = value.clone()
    return state


@pytest.mark.parametrize("wrap", [None, "state_dict", "model"])
def test_converts_and_loads_exactly(reference_state, tmp_path, wrap):
    official = tmp_path / "official.pth"
    torch.save(reference_state if wrap is None else {wrap: reference_state, "epoch": 3}, official)
    out = convert_checkpoint(official, tmp_path / "ours.pt")
    payload = load_checkpoint(out, text_encoder="clip")
    assert payload["config"] == CONFIG == {"dim": 512, "T": 200, "schedule": "reference", "width": "metres"}
    net = LGrasp6DNet(512)
    result = net.load_state_dict(payload["model"], strict=True)
    assert not result.missing_keys and not result.unexpected_keys
    for key, value in payload["model"].items():
        ref = reference_state["noise_predictor." + key]
        assert value.shape == ref.shape and torch.equal(value, ref.to(value.dtype))


def test_cli_and_errors(reference_state, tmp_path, capsys):
    official = tmp_path / "official.pth"
    torch.save(reference_state, official)
    assert main(["convert-checkpoint", str(official), str(tmp_path / "ours.pt")]) == 0
    assert "converted" in capsys.readouterr().out

    wrong_schedule = dict(reference_state, alphabar_t=Schedule.linear(200).buffers()["alphabar_t"])
    with pytest.raises(CheckpointError, match="alphabar_t"):
        convert_state_dict(wrong_schedule)
    missing = {k: v for k, v in reference_state.items() if "final_net.3.weight" not in k}
    with pytest.raises(CheckpointError, match="1 missing"):
        convert_state_dict(missing)
    extra = dict(reference_state, **{"noise_predictor.extra.weight": torch.zeros(1)})
    with pytest.raises(CheckpointError, match="1 unexpected"):
        convert_state_dict(extra)
    key = "noise_predictor.final_net.3.weight"
    reshaped = dict(reference_state, **{key: torch.zeros(8, 128)})
    with pytest.raises(CheckpointError, match="shape"):
        convert_state_dict(reshaped)

    corrupt = tmp_path / "corrupt.pth"
    corrupt.write_bytes(b"\x00garbage")
    assert main(["convert-checkpoint", str(corrupt), str(tmp_path / "x.pt")]) == 2
    err = capsys.readouterr().err.strip()
    assert "not a readable torch file" in err and "\n" not in err
