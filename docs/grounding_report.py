"""The grounding table of docs/grounding.md: a checkpoint's matcher on labelled folders, present and absent prompts.

Run from the repository root:
``python docs/grounding_report.py --checkpoint CKPT --set NAME=FOLDER [--set ...] [--absent 3] [--seed 1] [--json OUT]``.
A folder is anything ``lgrasp6d eval`` reads (a Grasp-Anything-6D folder, or a labels folder such as
``data/real-frames``). Per set: present prompts correct (found, IoU >= 0.5 with the label), the share
whose label some proposal covers, the share of labelled objects among the matcher's best three, present
prompts flagged (not found), and absent prompts (drawn from the set's other scenes, ``--seed``) flagged.
Labels only score. Choose settings on validation folders only.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from tqdm import tqdm

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from app.clouds.source_dataset import open_scenes  # noqa: E402
from model.evaluation.grounding_eval import MATCH_IOU, abstention_summary, score_grounding  # noqa: E402
from model.grounding.proposals import overlaps  # noqa: E402
from model.sampling.detector import Detector  # noqa: E402
from model.sampling.pipeline import Pipeline  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--checkpoint", required=True)
    ap.add_argument("--set", action="append", required=True, metavar="NAME=FOLDER")
    ap.add_argument("--absent", type=int, default=3, help="absent prompts per scene (default 3)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--max-scenes", type=int)
    ap.add_argument("--json", help="also write the records here")
    args = ap.parse_args()
    pipeline = Pipeline(Detector.from_checkpoint(args.checkpoint))
    if pipeline.grounder is None:
        raise SystemExit(f"{args.checkpoint} carries no grounding matcher (lgrasp6d train-matcher)")
    grounder, out = pipeline.grounder, {}
    print(f"{'set':24}{'present':>8}{'coverable':>10}{'top-3':>7}{'correct':>9}{'flagged':>9}{'absent':>8}{'flagged':>9}")
    for spec in args.set:
        name, folder = spec.split("=", 1)
        ds = open_scenes(folder)
        ids = ds.scene_ids()[: args.max_scenes] if args.max_scenes else ds.scene_ids()
        with tqdm(total=len(ids), desc=name, unit="scene", file=sys.stderr) as bar:
            present, absent = score_grounding(pipeline.ground, ds, ids, absent_per_scene=args.absent, seed=args.seed,
                                              progress=bar.update)
        cover, top3 = [], []
        for r in present:  # what the proposals and the matcher's order could have given
            points = ds.load_points(r["scene"])
            text = pipeline.detector.encode_text([r["prompt"]])[0].float().numpy()
            found, match = grounder.scores(points, r["prompt"], text)
            label = ds.load_mask(r["scene"], r["object"], len(points)).astype(bool)
            iou = overlaps(found.masks, label) if found.count else np.zeros(0)
            cover.append(bool((iou >= MATCH_IOU).any()))
            top3.append(bool((iou[np.argsort(-match.probs, kind="stable")[:3]] >= MATCH_IOU).any()))
        s = abstention_summary(present, absent)
        out[name] = {"summary": {**s, "coverable": float(np.mean(cover)), "top3": float(np.mean(top3))},
                     "present": present, "absent": absent}
        f = lambda v: "n/a" if v is None else f"{v:.2f}"  # noqa: E731
        print(f"{name:24}{s['present']:>8}{np.mean(cover):>10.2f}{np.mean(top3):>7.2f}{f(s['present_correct']):>9}"
              f"{f(s['present_flagged']):>9}{s['absent']:>8}{f(s['absent_flagged']):>9}")
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
