"""``lgrasp6d info DATASET [--json]``: what a dataset holds and which files are broken."""

from __future__ import annotations

import argparse
import json
import sys

from tqdm import tqdm

from model.io.dataset_summary import summarize
from model.errors import DatasetError
from model.io.ga6d_io import Dataset


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("dataset", help="a Grasp-Anything-6D root (folders pc/, pc_mask/, grasp/, grasp_prompt/ or their .zip)")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of a table")


def run(args: argparse.Namespace) -> int:
    try:
        dataset = Dataset(args.dataset)
    except DatasetError as exc:
        if args.json:  # a script reading stdout gets JSON either way
            print(json.dumps({"dataset": str(args.dataset), "error": str(exc)}))
        print(f"lgrasp6d info: error: {exc}", file=sys.stderr)
        return 2
    n = len(dataset)
    with tqdm(total=n, desc="reading", unit="scene", disable=n < 200 or not sys.stderr.isatty(), file=sys.stderr) as bar:
        summary = summarize(dataset, progress=bar.update)
    if args.json:
        print(json.dumps(summary.to_dict()))
        return 0
    rows = [
        ("dataset", summary.root),
        ("layout", ", ".join(f"{k}: {v}" for k, v in summary.layout.items())),
        ("scenes", summary.scenes),
        ("complete scenes", summary.complete_scenes),
        ("point clouds", summary.point_clouds),
        ("object masks", summary.masks),
        ("grasp files", summary.grasp_files),
        ("grasps", summary.grasps),
        ("prompt files", summary.prompt_files),
        ("prompts", summary.prompts),
        ("problems", len(summary.problems)),
    ]
    width = max(len(k) for k, _ in rows)
    for key, value in rows:
        print(f"{key:<{width}}  {value}")
    for p in summary.problems:
        print(f"  {p['file']}: {p['reason']}")
    return 0
