"""``lgrasp6d plant-noise DATASET --out DIR --rate P --seed S``: a copy of a Grasp-Anything-6D folder with 6-D label errors planted.

The truth goes to ``DIR/label_noise.json`` (scene, object, grasp index, kind), so a review queue can be
measured on any dataset (:mod:`annotate.review.plant_noise`). The source is never changed; the same seed
gives the same bytes.
"""

from __future__ import annotations

import argparse
import json
from collections import Counter

from tqdm import tqdm

from annotate.review.plant_noise import KINDS, plant_dataset
from model.io.ga6d_io import Dataset


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("dataset", help="a Grasp-Anything-6D folder (pc/, pc_mask/, grasp/, grasp_prompt/, or their .zip)")
    parser.add_argument("--out", required=True, help="where the copy with planted errors goes (a new or empty folder)")
    parser.add_argument("--rate", type=float, default=0.1, help="share of grasps made wrong (default 0.1)")
    parser.add_argument("--seed", type=int, default=0, help="the draw of the errors (same seed, same bytes)")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")


def run(args: argparse.Namespace) -> int:
    total = len(Dataset(args.dataset).scene_ids())
    with tqdm(total=total, unit="scene", desc="plant-noise", disable=args.json) as bar:
        report = plant_dataset(args.dataset, args.out, args.rate, args.seed, progress=bar.update)
    kinds = Counter(p.kind for p in report.planted)
    if args.json:
        print(json.dumps({"scenes": report.scenes, "grasps": report.grasps, "planted": len(report.planted),
                          "kinds": {k: kinds.get(k, 0) for k in KINDS}, "problems": report.problems}))
        return 0
    print(f"{args.out}: {report.scenes} scenes, {report.grasps} grasps, {len(report.planted)} planted errors "
          f"({', '.join(f'{k} {kinds.get(k, 0)}' for k in KINDS)}); the truth is in {args.out}/label_noise.json")
    for p in report.problems:
        print(f"  problem: {p['file']}: {p['reason']}")
    return 0
