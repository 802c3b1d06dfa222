"""Multi-process training through torchrun (DistributedDataParallel, gloo on CPU)."""

import json
import os
import shutil
import subprocess
from pathlib import Path

import pytest

from model.checkpoint import load_checkpoint

SCENES = Path(__file__).resolve().parents[2] / "scenes"


@pytest.mark.skipif(shutil.which("torchrun") is None, reason="torchrun is not on PATH")
def test_torchrun_two_processes_train_and_rank0_writes(tmp_path):
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    cmd = ["torchrun", "--nproc-per-node", "2", "-m", "app.cli", "train", "--data", str(SCENES), "--out", str(tmp_path),
           "--max-steps", "3", "--freeze-encoder", "--max-scenes", "2", "--split", "all", "--batch-scenes", "2",
           "--log-every", "1", "--checkpoint-every", "3"]
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300, cwd=Path(__file__).resolve().parents[2])
    assert proc.returncode == 0, proc.stderr[-2000:]
    rows = [json.loads(line) for line in (tmp_path / "log.jsonl").read_text().splitlines()]
    assert [r["step"] for r in rows] == [1, 2, 3]  # one writer: rank 0
    assert load_checkpoint(tmp_path / "last.pt")["step"] == 3


@pytest.mark.skipif(shutil.which("torchrun") is None, reason="torchrun is not on PATH")
def test_torchrun_resume_continues_on_every_rank(tmp_path):
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    base = ["torchrun", "--nproc-per-node", "2", "-m", "app.cli", "train", "--data", str(SCENES), "--out", str(tmp_path),
            "--freeze-encoder", "--max-scenes", "2", "--split", "all", "--batch-scenes", "2", "--log-every", "1",
            "--checkpoint-every", "2"]
    repo = Path(__file__).resolve().parents[2]
    for steps, extra in (("2", []), ("3", ["--resume"])):
        proc = subprocess.run([*base, "--max-steps", steps, *extra], capture_output=True, text=True, env=env, timeout=300, cwd=repo)
        assert proc.returncode == 0, proc.stderr[-2000:]
    assert load_checkpoint(tmp_path / "last.pt")["step"] == 3
