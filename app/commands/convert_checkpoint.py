"""``lgrasp6d convert-checkpoint OFFICIAL.pth OUT``: an official LGrasp6D checkpoint -> ours (CLIP, 512-D)."""

from __future__ import annotations

import argparse

from model.sampling.convert import CONFIG, convert_checkpoint


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("official", help="checkpoint of the reference implementation (.pth; read with weights_only=True)")
    parser.add_argument("out", help="where to write our checkpoint (text encoder clip, width in metres)")


def run(args: argparse.Namespace) -> int:
    out = convert_checkpoint(args.official, args.out)
    print(f"{out}: converted (text encoder clip, config {CONFIG}); use it with --checkpoint {out}")
    return 0
