"""``lgrasp6d export``: a Grasp-Anything-6D folder of exactly the accepted grasps, plus review.json."""

from __future__ import annotations

import argparse

from annotate.review.export import export_reviewed
from annotate.review.review_store import ReviewStore


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--store", required=True, help="review store (review.sqlite)")
    parser.add_argument("--data", required=True, help="the lifted Grasp-Anything-6D folder the store describes")
    parser.add_argument("--out", required=True, help="folder to write")
    parser.add_argument("--include", choices=("auto_ok", "all"),
                        help="auto_ok: also the grasps the filters passed and nobody reviewed; all: every grasp, rejected ones "
                             "too, so review.json carries every decision (`lgrasp6d review --init OUT` restores them)")


def run(args: argparse.Namespace) -> int:
    report = export_reviewed(ReviewStore(args.store), args.data, args.out, include_auto_ok=args.include == "auto_ok",
                             include_all=args.include == "all")
    print(f"exported {report.grasps} grasps of {report.scenes} scenes to {args.out}"
          + (f"; {report.not_exported} accepted grasps had no valid pose (see review.json)" if report.not_exported else ""))
    return 0
