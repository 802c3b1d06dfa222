"""Strip a training run's ``last.pt`` to the shipped checkpoint: weights, config, encoder, step (no optimiser state).

Run: ``python docs/slim_checkpoint.py runs/centred/last.pt checkpoints/lgrasp6d-minilm.pt``.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from model.checkpoint import load_checkpoint, save_checkpoint  # noqa: E402


def main(src: str, dst: str) -> int:
    state = load_checkpoint(src)
    path = save_checkpoint(dst, state["model"], state["config"], state["text_encoder"], step=state["step"])
    print(f"{path}: step {state['step']}, {path.stat().st_size / 2**20:.1f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:3]))
