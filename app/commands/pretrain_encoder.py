"""``lgrasp6d pretrain-encoder --data DIR --init CKPT --out RUN_DIR``: train sa2 and the segmentation head on a CPU budget."""

from __future__ import annotations

import argparse
import sys

from model.training.encoder_pretrain import PretrainConfig, pretrain


def add_arguments(parser: argparse.ArgumentParser) -> None:
    d = PretrainConfig(data="", init="", out="")
    parser.add_argument("--data", required=True, help="training folder (Grasp-Anything-6D layout with pc_mask)")
    parser.add_argument("--init", required=True, metavar="CKPT", help="a segmenting checkpoint (trained with --segment) to start from")
    parser.add_argument("--out", required=True, help="run folder: last.pt (the checkpoint, resumable), log.jsonl")
    parser.add_argument("--max-steps", type=int, default=d.max_steps, help=f"optimiser steps (default {d.max_steps})")
    parser.add_argument("--batch-scenes", type=int, default=d.batch_scenes, help=f"scene-prompt pairs per step (default {d.batch_scenes})")
    parser.add_argument("--centroids", type=int, default=d.centroids,
                        help=f"sa2 centroids computed per pair and step, of 512 (default {d.centroids})")
    parser.add_argument("--views", type=int, default=d.views, help=f"cached sa1 encodings per scene (default {d.views})")
    parser.add_argument("--lr", type=float, default=d.lr, help=f"Adam learning rate (default {d.lr:g})")
    parser.add_argument("--weight-decay", type=float, default=d.weight_decay, help=f"Adam weight decay (default {d.weight_decay:g})")
    parser.add_argument("--seed", type=int, default=d.seed)
    parser.add_argument("--split", default=d.split, choices=["train", "all"], help="the 80%% split or every scene (default all)")
    parser.add_argument("--max-scenes", type=int, default=None, help="use only the first K scenes of the split")
    parser.add_argument("--checkpoint-every", type=int, default=d.checkpoint_every,
                        help=f"steps between checkpoints and validation (default {d.checkpoint_every})")
    parser.add_argument("--log-every", type=int, default=d.log_every, help=f"steps between log lines (default {d.log_every})")
    parser.add_argument("--val", action="append", default=[], metavar="DIR",
                        help="a validation folder whose mean centroid IoU is logged at each checkpoint (repeatable)")
    parser.add_argument("--cache", metavar="DIR", default=None, help="keep the scenes' sa1 encodings in DIR for later runs")
    parser.add_argument("--resume", action="store_true", help="continue from RUN_DIR/last.pt")


def run(args: argparse.Namespace) -> int:
    cfg = PretrainConfig(
        data=args.data, init=args.init, out=args.out, max_steps=args.max_steps, batch_scenes=args.batch_scenes,
        centroids=args.centroids, views=args.views, lr=args.lr, weight_decay=args.weight_decay, seed=args.seed,
        split=args.split, max_scenes=args.max_scenes, checkpoint_every=args.checkpoint_every,
        log_every=args.log_every, val=list(args.val), cache_dir=args.cache,
    )
    path = pretrain(cfg, resume=args.resume, progress=sys.stderr.isatty())
    print(f"checkpoint: {path}")
    return 0
