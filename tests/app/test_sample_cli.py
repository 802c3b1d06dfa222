"""``lgrasp6d sample`` and ``lgrasp6d eval`` from the command line: outputs, exit codes, one-line errors."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from app.cli import main
from model.sampling import default_checkpoint
from model.io.checkpoint import save_checkpoint
from model.network.network import LGrasp6DNet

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
    assert "steps must be an integer in 1..200" in _error(capsys, [*_sample(*ck), "--steps", "500"])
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
    monkeypatch.setattr(default_checkpoint, "DEFAULT_CHECKPOINT", tmp_path / "absent.pt")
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
    assert "steps must be an integer in 1..200" in _error(capsys, [*argv, "--steps", "0"])


def test_same_seed_same_poses_in_two_separate_processes(ckpt, tmp_path):
    """Two fresh interpreters (own hash seeds, own caches) given ``--seed 11`` write bit-identical grasps."""
    outs = [tmp_path / "a.npz", tmp_path / "b.npz"]
    procs = []
    for out in outs:  # run side by side: the start-up dominates and the two share nothing
        env = {**os.environ, "LGRASP6D_CACHE_DIR": str(out.with_suffix(".cache"))}
        env.pop("PYTHONHASHSEED", None)
        cmd = [sys.executable, "-m", "app.cli", *_sample("--checkpoint", str(ckpt), "--seed", "11", "--out", str(out))]
        procs.append(subprocess.Popen(cmd, cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True))
    for proc in procs:
        _, err = proc.communicate(timeout=300)
        assert proc.returncode == 0, err[-2000:]
    with np.load(outs[0]) as a, np.load(outs[1]) as b:
        assert a["poses"].shape == (5, 4, 4)
        np.testing.assert_array_equal(a["poses"], b["poses"])
        np.testing.assert_array_equal(a["widths"], b["widths"])
        first = a["poses"].copy()
    other = tmp_path / "c.npz"
    assert main([*_sample("--checkpoint", str(ckpt), "--seed", "12", "--out", str(other))]) == 0
    with np.load(other) as c:
        assert not np.allclose(c["poses"], first), "another seed gives other grasps (the comparison is not vacuous)"


def test_bounds_are_checked_before_the_model_loads(capsys, monkeypatch):
    """The API's limits, refused in a fraction of a second: no checkpoint is read for a request out of bounds."""
    from model.sampling.detector import Detector

    def no_load(*args, **kwargs):
        raise AssertionError("the model was loaded before the arguments were checked")

    monkeypatch.setattr(Detector, "from_checkpoint", no_load)
    argv = _sample()
    assert "at most 300 are allowed" in _error(capsys, [*argv[:6], "x" * 10_000, *argv[7:]])
    assert "1..1024, got 100000; up to 16384 with --allow-large-n" in _error(capsys, [*argv, "--n", "100000"])
    assert "steps must be an integer in 1..200, got 0" in _error(capsys, [*argv, "--steps", "0"])
    assert "oversample must be an integer in 1..8" in _error(capsys, [*argv, "--oversample", "50"])
    assert "w must be a number in 0..10" in _error(capsys, [*argv, "--w", "99"])
    negatives = [a for i in range(9) for a in ("--negative", f"object {i}")]
    assert "at most 8 are allowed" in _error(capsys, [*argv, *negatives])
    assert "1..16384, got 100000" in _error(capsys, [*argv, "--n", "100000", "--allow-large-n"])
    with pytest.raises(AssertionError, match="model was loaded"):  # in bounds with the explicit option: it goes on
        main([*argv, "--n", "2000", "--allow-large-n"])


@pytest.mark.parametrize("field, inside, outside", [
    ("n", 1024, 1025), ("steps", 200, 201), ("oversample", 8, 9), ("w", 10.0, 10.5), ("w_neg", 10.0, 11.0),
    ("seed", 2**31 - 1, 2**31), ("prompt", "x" * 300, "x" * 301),
    ("negatives", ["y"] * 8, ["y"] * 9),
])
def test_the_api_and_the_commands_share_one_set_of_bounds(field, inside, outside):
    from pydantic import ValidationError

    from app.api.schemas import DetectParams
    from model.errors import InputError
    from model.sampling.plan import DetectRequest

    base = {"prompt": "grasp the mug", "npg": True}

    def request(value):
        kw = {**base, field: tuple(value) if field == "negatives" else value}
        return DetectRequest(**kw)

    DetectParams(**{**base, field: inside})
    request(inside).check_bounds()
    with pytest.raises(ValidationError):
        DetectParams(**{**base, field: outside})
    with pytest.raises(InputError):
        request(outside).check_bounds()


def _metrics_without_timing(out: dict) -> dict:
    """The eval JSON less what depends on the clock (IT seconds)."""
    drop = {"it_s"}
    return {k: ({kk: vv for kk, vv in v.items() if kk not in drop} if isinstance(v, dict) else v)
            for k, v in out.items() if k not in drop}


def test_eval_on_workers_gives_the_metrics_of_one_process(ckpt, capsys, tmp_path):
    """``eval --workers 2`` (processes, and Ray where installed): every metric and per-pair record as one process gives."""
    argv = ["eval", "--checkpoint", str(ckpt), "--data", str(SCENES), "--split", "all", "--n", "4", "--steps", "2",
            "--max-pairs", "10", "--json"]
    runs = {"local": argv, "processes": [*argv, "--workers", "2"]}
    try:
        import ray  # noqa: F401
        runs["ray"] = [*argv, "--workers", "2", "--executor", "ray"]
    except ImportError:
        pass
    outs = {}
    for name, args in runs.items():
        per_pair = tmp_path / f"{name}.jsonl"
        assert main([*args, "--per-pair", str(per_pair)]) == 0
        outs[name] = (_metrics_without_timing(json.loads(capsys.readouterr().out)),
                      [_metrics_without_timing(json.loads(line)) for line in per_pair.read_text().splitlines()])
    assert outs["local"][0]["pairs"] == 10
    for name in runs:
        assert outs[name] == outs["local"], f"{name} differs from one process"
    assert "--workers must be at least 1" in _error(capsys, [*argv, "--workers", "0"])
