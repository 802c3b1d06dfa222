"""Multi-process training through torchrun (DistributedDataParallel, gloo on CPU).

Launched as ``sys.executable -m torch.distributed.run`` (what the ``torchrun`` script runs), so the
tests run under any interpreter, e.g. ``venv/bin/python -m pytest`` without an activated venv.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

from model.io.checkpoint import load_checkpoint

REPO = Path(__file__).resolve().parents[2]
SCENES = REPO / "scenes"
TORCHRUN = [sys.executable, "-m", "torch.distributed.run", "--nproc-per-node", "2"]


def _train(tmp_path, *args):
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    cmd = [*TORCHRUN, "-m", "app.cli", "train", "--data", str(SCENES), "--out", str(tmp_path), "--freeze-encoder",
           "--max-scenes", "2", "--split", "all", "--batch-scenes", "2", "--log-every", "1", *args]
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300, cwd=REPO)
    assert proc.returncode == 0, proc.stderr[-2000:]


def test_torchrun_two_processes_train_and_rank0_writes(tmp_path):
    _train(tmp_path, "--max-steps", "3", "--checkpoint-every", "3")
    rows = [json.loads(line) for line in (tmp_path / "log.jsonl").read_text().splitlines()]
    assert [r["step"] for r in rows] == [1, 2, 3]  # one writer: rank 0
    assert load_checkpoint(tmp_path / "last.pt")["step"] == 3


def test_torchrun_resume_continues_on_every_rank(tmp_path):
    for steps, extra in (("2", []), ("3", ["--resume"])):
        _train(tmp_path, "--checkpoint-every", "2", "--max-steps", steps, *extra)
    assert load_checkpoint(tmp_path / "last.pt")["step"] == 3
