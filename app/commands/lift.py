"""``lgrasp6d lift``: lift Grasp-Anything 2D rectangles to 6-DoF grasps, filter them, fill the review store."""

from __future__ import annotations

import argparse
import sys

from annotate.lift_job import lift_dataset, parse_shard
from app.commands.executor_options import add_executor_arguments
from annotate.doubt.model_opinion import OpinionSource
from model.errors import LGrasp6DError
from model.sampling.default_checkpoint import resolve_checkpoint


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--src", required=True, help="Grasp-Anything 2D folder (image/, grasp_label_positive/, mask/, prompt/)")
    parser.add_argument("--depth", help="depth maps, {scene}.npy in metres or {scene}.png 16-bit millimetres (default SRC/depth)")
    parser.add_argument("--out", required=True, help="Grasp-Anything-6D folder to write (resumable: finished scenes are skipped)")
    parser.add_argument("--store", help="review store (default OUT/review.sqlite)")
    add_executor_arguments(parser, "workers lifting and scoring the scenes, each loading the model once",
                           "the files and the store are those of one process either way")
    parser.add_argument("--checkpoint", help="detector whose evaluator and samples join each grasp's doubt score "
                        "(default: the shipped checkpoint, when there is one)")
    parser.add_argument("--no-model-doubt", action="store_true",
                        help="doubt scores from the point cloud's margins only (no model is loaded; faster)")
    parser.add_argument("--device", help="torch device for the model (default: cuda when available, else cpu)")
    parser.add_argument("--shard", default="0/1", help="I/N: lift only scenes I, I+N, I+2N, ... of the sorted list, to split "
                        "a dataset by hand across machines without a cluster (default 0/1)")


def _opinion(args: argparse.Namespace) -> OpinionSource | None:
    """The detector each worker loads for its opinion in the doubt scores, or None (asked for, or no model: then say so)."""
    if args.no_model_doubt:
        return None
    try:
        path = resolve_checkpoint(args.checkpoint)
    except LGrasp6DError as exc:
        if args.checkpoint:
            raise
        print(f"lgrasp6d lift: doubt scores without the model's opinion: {exc}", file=sys.stderr)
        return None
    return OpinionSource(str(path), args.device)


def run(args: argparse.Namespace) -> int:
    report = lift_dataset(
        args.src,
        args.out,
        depth_dir=args.depth,
        store_path=args.store,
        workers=args.workers,
        shard=parse_shard(args.shard),
        progress=sys.stderr.isatty(),
        opinion=_opinion(args),
        executor=args.executor,
        address=args.ray_address,
    )
    print(report.summary())
    return 1 if report.failed else 0
