"""Make a training run's ``last.pt`` the shipped checkpoint: weights, config, encoder, step (no optimiser
state), plus the sampling defaults measured on the validation scenes and, optionally, an evaluator.

Run (the shipped file, MODEL_CARD.md):
``python docs/slim_checkpoint.py runs/negbranch1/last.pt checkpoints/lgrasp6d-minilm.pt --npg --guidance cfg --w 1.5
--anchor mixture --evaluator-from checkpoints/lgrasp6d-minilm.pt``.

``--npg`` / ``--no-npg`` record ``sampling.npg`` (whether the viewer, the API and ``lgrasp6d sample``
guide when not told); ``--guidance``, ``--w``, ``--w-neg`` what "NPG on" means; ``--anchor`` the
anchor prior sampling uses (``mean`` or ``mixture``; the weights are the same network either way);
``--evaluator-from`` copies another checkpoint's learned grasp evaluator.
"""

from __future__ import annotations

import argparse
import sys

from model.io.checkpoint import load_checkpoint, save_checkpoint, with_evaluator
from model.sampling.guidance import FORMS, guidance_form
from model.network.network import ANCHOR_MODES


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("src")
    ap.add_argument("dst")
    npg = ap.add_mutually_exclusive_group()
    npg.add_argument("--npg", dest="npg", action="store_true", default=None)
    npg.add_argument("--no-npg", "--default-no-npg", dest="npg", action="store_false")
    ap.add_argument("--guidance", choices=FORMS)
    ap.add_argument("--w", type=float)
    ap.add_argument("--w-neg", type=float)
    ap.add_argument("--anchor", choices=ANCHOR_MODES)
    ap.add_argument("--evaluator-from", metavar="CKPT")
    args = ap.parse_args(argv)
    state = load_checkpoint(args.src)
    config = dict(state["config"])
    sampling = dict(config.get("sampling") or {})
    if args.npg is not None:
        sampling["npg"] = args.npg
    if args.guidance is not None:
        form = guidance_form(args.guidance, args.w, args.w_neg)  # checks the scales fit the form
        sampling.update(guidance=form.name, w=form.w, w_neg=form.w_neg)
    config["sampling"] = sampling
    if args.anchor is not None:
        config["anchor"] = args.anchor
    evaluator = load_checkpoint(args.evaluator_from).get("evaluator") if args.evaluator_from else state.get("evaluator")
    path = save_checkpoint(args.dst, state["model"], config, state["text_encoder"], step=state["step"])
    if evaluator is not None:
        with_evaluator(path, path, evaluator)
    print(f"{path}: step {state['step']}, sampling {sampling}, anchor {config.get('anchor')}, "
          f"evaluator {'yes' if evaluator is not None else 'no'}, {path.stat().st_size / 2**20:.1f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
