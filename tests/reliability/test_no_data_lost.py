"""No data lost: review decisions survive SIGKILL at random points; training resumes from the last complete checkpoint."""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from annotate.review.review_store import ReviewStore

REVIEWER = r"""
import sys
from annotate.review.review_store import ReviewStore
store = ReviewStore(sys.argv[1])
start, stop = int(sys.argv[2]), int(sys.argv[3])
for k in range(start, stop):
    store.decide("s", k % 50, [k % 20], "accepted" if k % 3 else "rejected", f"r{k}")
    print(k, flush=True)  # acknowledged: the decision is committed
"""


def test_review_store_survives_random_kills_during_1000_decisions(tmp_path):
    path = tmp_path / "review.sqlite"
    store = ReviewStore(path, create=True)
    for obj in range(50):
        store.put_lifted("s", obj, np.tile(np.eye(4), (20, 1, 1)), np.full(20, 0.05), [None] * 20)
    store.close()
    rng = np.random.default_rng(0)
    acknowledged: set[int] = set()
    next_k, kills = 0, 0
    while next_k < 1000:
        proc = subprocess.Popen([sys.executable, "-c", REVIEWER, str(path), str(next_k), "1000"], stdout=subprocess.PIPE, text=True)
        budget = int(rng.integers(20, 300))  # kill after this many acknowledgements (or let it finish)
        for line in proc.stdout:
            acknowledged.add(int(line))
            budget -= 1
            if budget == 0:
                proc.send_signal(signal.SIGKILL)
                kills += 1
                break
        proc.wait()
        con = sqlite3.connect(path)
        assert con.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
        done = {int(r[0][1:]) for r in con.execute("SELECT reviewer FROM decisions")}
        con.close()
        assert acknowledged <= done, f"acknowledged decisions lost after kill {kills}: {sorted(acknowledged - done)[:5]}"
        next_k = max(done) + 1 if done else 0
    assert kills >= 3
    history = ReviewStore(path).history()
    assert sorted(int(h["reviewer"][1:]) for h in history) == list(range(1000)), "each decision exactly once"


def test_training_resumes_from_the_last_complete_checkpoint(tmp_path):
    run = tmp_path / "run"
    scenes = Path(__file__).resolve().parents[2] / "scenes"
    def cmd(max_steps: int) -> list[str]:
        return [sys.executable, "-m", "app.cli", "train", "--data", str(scenes), "--out", str(run), "--max-steps", str(max_steps),
                "--freeze-encoder", "--token-views", "1", "--max-scenes", "2", "--batch-scenes", "2", "--checkpoint-every", "20",
                "--log-every", "10"]

    env = dict(os.environ, OMP_NUM_THREADS="1")
    proc = subprocess.Popen(cmd(400), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    deadline = time.monotonic() + 240
    ckpt = run / "last.pt"
    from model.io.checkpoint import load_checkpoint

    while time.monotonic() < deadline and proc.poll() is None:
        if ckpt.is_file():
            try:
                if load_checkpoint(ckpt)["step"] >= 40:
                    break
            except Exception:  # noqa: BLE001 - a reader may race the rename; the next poll sees a whole file
                pass
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    state = load_checkpoint(ckpt)  # the last complete checkpoint loads
    step = state["step"]
    assert step >= 40 and step % 20 == 0
    resumed = subprocess.run([*cmd(step + 20), "--resume"], env=env, capture_output=True, text=True, timeout=300)
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    assert load_checkpoint(ckpt)["step"] == step + 20
    steps = [int(line.split('"step": ')[1].split(",")[0]) for line in (run / "log.jsonl").read_text().splitlines()]
    assert steps[-1] == step + 20 and all(s > 0 for s in steps)
