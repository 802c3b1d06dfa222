"""``lgrasp6d train-matcher``: train the grounding matcher on labelled synthetic scenes and ship it inside a checkpoint.

The matcher chooses which of a cloud's proposals a prompt names, or none (``model.grounding``). It reads
the prompts through the checkpoint's own text encoder, so it is stored in that checkpoint: every front
end that loads it then grounds each prompt, grasps the chosen object and says when nothing matches.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from model.errors import LGrasp6DError
from model.evaluation.grounding_eval import abstention_summary, score_grounding
from model.grounding.ground import Grounder
from model.io.checkpoint import with_grounding
from model.io.ga6d_io import Dataset
from model.sampling.default_checkpoint import resolve_checkpoint
from model.sampling.detector import Detector
from model.training.matcher_train import ABSENT_PER_SCENE, MEMBERS, MatcherData, build_data, load_data, save_data, train_matcher


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--checkpoint", help="the grasp model to carry the matcher (default: the shipped checkpoint)")
    parser.add_argument("--data", required=True, nargs="+", metavar="DIR",
                        help="training scenes: Grasp-Anything-6D folders with masks (e.g. synth --style robot, ga6d, tabletop); "
                        "never an evaluation set")
    parser.add_argument("--val", metavar="DIR", help="validation scenes: correct, flagged and absent-flagged rates reported on them")
    parser.add_argument("--out", required=True, help="checkpoint to write: the grasp model unchanged, plus the matcher")
    parser.add_argument("--max-scenes", type=int, metavar="N", help="use only the first N scenes of each --data folder")
    parser.add_argument("--epochs", type=int, default=40, help="passes over the prompts (default 40)")
    parser.add_argument("--hidden", type=int, default=128, help="the matcher's width (default 128)")
    parser.add_argument("--members", type=int, default=MEMBERS,
                        help=f"matchers trained with seeds SEED, SEED+1, ... whose probabilities are averaged (default {MEMBERS})")
    parser.add_argument("--absent-per-scene", type=int, default=ABSENT_PER_SCENE,
                        help=f"prompts of other scenes per scene, trained to match nothing (default {ABSENT_PER_SCENE})")
    parser.add_argument("--seed", type=int, default=0, help="training and absent-prompt seed (default 0)")
    parser.add_argument("--cache", metavar="DIR", help="folder for each --data folder's proposal features: a second run skips them")


def _folder_data(folder: str, args: argparse.Namespace, cache: Path | None) -> MatcherData:
    """One folder's proposal features and prompts; its absent prompts drawn with ``--seed`` alone (the same with or
    without the cache, whatever the other folders)."""
    path = None if cache is None else cache / f"{Path(folder).resolve().name}-{args.max_scenes or 'all'}-a{args.absent_per_scene}-s{args.seed}.npz"
    if path is not None and path.is_file():
        print(f"lgrasp6d train-matcher: reading proposal features from {path}", file=sys.stderr)
        return load_data(path)
    dataset = Dataset(folder)
    ids = dataset.scene_ids()[: args.max_scenes] if args.max_scenes else dataset.scene_ids()
    if not ids:
        raise LGrasp6DError(f"{folder}: no scenes")
    with tqdm(total=len(ids), desc=f"proposals {Path(folder).name}", unit="scene", file=sys.stderr) as bar:
        data = build_data(dataset, ids, np.random.default_rng(args.seed), args.absent_per_scene, progress=bar.update)
    if path is not None:
        save_data(data, path)
    return data


def _merge(parts: list[MatcherData]) -> MatcherData:
    out = MatcherData()
    for part in parts:
        offset = len(out.feats)
        out.feats += part.feats
        out.scene_ids += part.scene_ids
        out.examples += [(s + offset, p, t) for s, p, t in part.examples]
        out.pairs += part.pairs
    return out


def run(args: argparse.Namespace) -> int:
    for name in ("epochs", "hidden", "members"):
        if getattr(args, name) < 1:
            raise LGrasp6DError(f"--{name} must be >= 1, got {getattr(args, name)}")
    if args.absent_per_scene < 0:
        raise LGrasp6DError(f"--absent-per-scene must be >= 0, got {args.absent_per_scene}")
    source = resolve_checkpoint(args.checkpoint)
    detector = Detector.from_checkpoint(source, device="cpu")
    cache = Path(args.cache) if args.cache else None
    data = _merge([_folder_data(folder, args, cache) for folder in args.data])
    prompts = sorted({p for _, p, _ in data.examples})
    text = dict(zip(prompts, detector.encode_text(prompts).float().numpy()))
    usable = sum(1 for _, _, t in data.examples if t)
    print(f"lgrasp6d train-matcher: {len(data.feats)} scenes, {usable} usable prompts "
          f"({len(data.examples) - usable} named objects no proposal covers, not trained on)", file=sys.stderr)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # a network this small trains faster on one thread, and far faster beside other work
    bar = tqdm(total=args.epochs * args.members, desc="train matcher", unit="epoch", file=sys.stderr)

    def log(line: str) -> None:
        bar.update(1)
        bar.set_postfix_str(line.split(": ", 1)[-1])

    model = train_matcher(data, text, epochs=args.epochs, hidden=args.hidden, seed=args.seed, members=args.members, log=log,
                          info={"data": [Path(d).name for d in args.data], "max_scenes": args.max_scenes})
    bar.close()
    torch.set_num_threads(threads)
    summary = None
    if args.val:
        val = Dataset(args.val)
        grounder = Grounder(model)
        embed = {}

        def ground(points, prompt):
            if prompt not in embed:
                embed[prompt] = detector.encode_text([prompt])[0].float().numpy()
            return grounder.ground(points, prompt, embed[prompt])

        with tqdm(total=len(val.scene_ids()), desc="validation", unit="scene", file=sys.stderr) as vbar:
            present, absent = score_grounding(ground, val, val.scene_ids(), seed=args.seed + 1, progress=vbar.update)
        summary = abstention_summary(present, absent)
        model.info["validation"] = {"folder": Path(args.val).name, **summary}
    with_grounding(source, args.out, model.to_payload())
    print(json.dumps({"out": args.out, "scenes": len(data.feats), "prompts": usable, "validation": summary}))
    return 0
