"""``lgrasp6d sample`` and ``lgrasp6d eval`` from the command line: outputs, exit codes, one-line errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from app.cli import main
from app.commands import sample as sample_cmd
from model.checkpoint import save_checkpoint
from model.network import LGrasp6DNet

REPO = Path(__file__).resolve().parents[2]
SCENES = REPO / "scenes"




def scene_id() -> str:
    return sorted(p.stem for p in (SCENES / "pc").glob("*.npy"))[0]


def _sample(*extra):
    return ["sample", "--data", str(SCENES), "--scene", scene_id(), "--prompt", "Take the blue mug", "--n", "5", "--steps", "3", "--device", "cpu", *extra]


def test_npz_and_json(ckpt, tmp_path, capsys):
    out = tmp_path / "grasps.npz"
    assert main([*_sample("--checkpoint", str(ckpt), "--out", str(out), "--json")]) == 0
    printed = json.loads(capsys.readouterr().out)
    with np.load(out) as npz:
        assert {"poses", "widths", "vectors", "encode_s", "sample_s"} <= set(npz.files)
        assert npz["poses"].shape == (5, 4, 4) and npz["widths"].shape == (5,) and npz["vectors"].shape == (5, 7)
        np.testing.assert_allclose(np.array(printed["vectors"]), npz["vectors"])
        assert float(npz["encode_s"]) > 0
    assert main([*_sample("--checkpoint", str(ckpt), "--negative", "Pick the pink bowl")]) == 0
    assert "5 grasps" in capsys.readouterr().out


def _error(capsys, argv) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and err.startswith("lgrasp6d ")
    return err


def test_bad_input_exits_2_with_one_line(ckpt, tmp_path, capsys, monkeypatch):
    ck = ["--checkpoint", str(ckpt)]
    assert "unknown scene 'nope'" in _error(capsys, [*_sample(*ck)[:4], "nope", *_sample(*ck)[5:]])
    assert "prompt is empty" in _error(capsys, [*_sample(*ck)[:6], " ", *_sample(*ck)[7:]])
    assert "DDIM steps must be in 1..200" in _error(capsys, [*_sample(*ck), "--steps", "500"])
    assert "DDPM runs all 200 steps" in _error(capsys, [*_sample(*ck), "--sampler", "ddpm"])
    corrupt = tmp_path / "corrupt.pt"
    corrupt.write_bytes(b"garbage")
    assert "not a readable checkpoint" in _error(capsys, _sample("--checkpoint", str(corrupt)))
    config = {"dim": 512, "T": 200, "schedule": "paper", "width": "normalized"}
    clip = save_checkpoint(tmp_path / "c.pt", LGrasp6DNet(512).state_dict(), config, "clip")
    monkeypatch.delenv("LGRASP6D_CLIP_WEIGHTS", raising=False)
    assert "text encoder 'clip' needs" in _error(capsys, _sample("--checkpoint", str(clip)))
    mislabelled = save_checkpoint(tmp_path / "m.pt", LGrasp6DNet(512).state_dict(), config, "minilm")
    assert "width 512 does not match text encoder 'minilm'" in _error(capsys, _sample("--checkpoint", str(mislabelled)))
    monkeypatch.setattr(sample_cmd, "DEFAULT_CHECKPOINT", tmp_path / "absent.pt")
    assert "train one with `lgrasp6d train` or pass --checkpoint" in _error(capsys, _sample())
    pc_less = tmp_path / "data"
    (pc_less / "grasp_prompt").mkdir(parents=True)
    (pc_less / "grasp_prompt" / "s.pkl").write_bytes(b"")
    assert "no point cloud" in _error(capsys, ["sample", "--data", str(pc_less), "--scene", "s", "--prompt", "x", *ck])


def test_eval_json(ckpt, capsys):
    argv = ["eval", "--checkpoint", str(ckpt), "--data", str(SCENES), "--n", "4", "--steps", "2", "--max-pairs", "2", "--json"]
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["pairs"] == 2 and out["pairs_per_metric"]["cr"] == 2
    assert {"cr", "emd", "cfr", "it_s", "target_rate", "confusion_rate"} <= set(out)
    assert main(argv[:-1]) == 0 and "coverage rate (CR)" in capsys.readouterr().out
    assert "DDIM steps" in _error(capsys, [*argv, "--steps", "0"])
