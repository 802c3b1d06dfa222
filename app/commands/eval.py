"""``lgrasp6d eval``: a checkpoint's CR, EMD, CFR, IT, target and confusion rates over a split."""

from __future__ import annotations

import argparse
import json
import sys

from app.commands.sample import add_sampler_arguments, resolve_checkpoint
from model.detector import Detector
from model.errors import LGrasp6DError
from model.evaluate import METRICS, evaluate
from model.ga6d_io import Dataset

LABELS = {
    "cr": "coverage rate (CR)",
    "emd": "earth mover's distance (EMD)",
    "cfr": "collision-free rate (CFR)",
    "it_s": "inference time per pair (IT, s)",
    "target_rate": "target rate",
    "confusion_rate": "confusion rate",
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_sampler_arguments(parser)
    parser.add_argument("--split", choices=("test", "train", "all"), default="test", help="scenes sorted by name: last 20 %% (test), first 80 %% (train) or all")
    parser.add_argument("--max-pairs", type=int, metavar="K", help="evaluate only the first K scene-prompt pairs")
    parser.add_argument(
        "--fine-grained",
        action="store_true",
        help="only scenes with a same-category distractor (two prompts ending in the same noun)",
    )


def run(args: argparse.Namespace) -> int:
    if args.n < 1:
        raise LGrasp6DError(f"--n must be >= 1, got {args.n}")
    if args.max_pairs is not None and args.max_pairs < 1:
        raise LGrasp6DError(f"--max-pairs must be >= 1, got {args.max_pairs}")
    dataset = Dataset(args.data)
    detector = Detector.from_checkpoint(resolve_checkpoint(args.checkpoint), device=args.device)
    # fail on bad sampler settings before the first pair, not after a progress bar appears
    detector.check_request("x", args.n, args.sampler, args.steps, 1)
    npg = detector.guidance(args.npg)
    result = evaluate(
        detector,
        dataset,
        split=args.split,
        n=args.n,
        sampler=args.sampler,
        steps=args.steps,
        w=args.w,
        npg=npg,
        seed=args.seed,
        max_pairs=args.max_pairs,
        fine_grained=args.fine_grained,
    )
    if args.json:
        print(json.dumps({**result.to_dict(), "npg": npg, "w": args.w if npg else None}))
        return 0
    if result.pairs == 0:
        reasons = ", ".join(f"{v} {k.replace('_', ' ')}" for k, v in result.skipped_scenes.items() if v)
        print(f"no scene-prompt pairs in the {args.split} split of {args.data} (scenes skipped: {reasons or 'none'})", file=sys.stderr)
    width = max(len(v) for v in LABELS.values())
    print(f"{'guidance':<{width}}  {f'NPG w = {args.w:g}' if npg else 'none (plain conditional)'}")
    print(f"{'pairs':<{width}}  {result.pairs}")
    for key in METRICS:
        value = result.metrics[key]
        shown = "n/a" if value is None else f"{value:.4f}"
        print(f"{LABELS[key]:<{width}}  {shown:>8}  ({result.pairs_per_metric[key]} pairs)")
    return 0
