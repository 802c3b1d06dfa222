"""Strip a training run's ``last.pt`` to the shipped checkpoint: weights, config, encoder, step (no optimiser state).

Run: ``python docs/slim_checkpoint.py RUN/last.pt checkpoints/lgrasp6d-minilm.pt [--default-no-npg]``.
``--default-no-npg`` records ``sampling.npg = false``: the viewer, the API and ``lgrasp6d sample``
then start without negative guidance (the choice measured on the validation scenes, MODEL_CARD.md).
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from model.checkpoint import load_checkpoint, save_checkpoint  # noqa: E402


def main(src: str, dst: str, *flags: str) -> int:
    state = load_checkpoint(src)
    config = dict(state["config"])
    if "--default-no-npg" in flags:
        config["sampling"] = {**(config.get("sampling") or {}), "npg": False}
    path = save_checkpoint(dst, state["model"], config, state["text_encoder"], step=state["step"])
    print(f"{path}: step {state['step']}, {path.stat().st_size / 2**20:.1f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:]))
