"""``lgrasp6d eval``: grasp success, CR/EMD (reference and twin-aware), CFR, IT, target and confusion rates, delivered and raw."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from dataclasses import replace

from app.clouds.source_dataset import SourceDataset, open_scenes
from app.commands.executor_options import add_executor_arguments, uses_workers
from app.commands.sample import add_sampler_arguments, pipeline_from_args, request_from_args
from model.errors import LGrasp6DError
from model.evaluation.evaluate import SMALL_OBJECT_POINTS, EvalWorkers, evaluate
from model.sampling.default_checkpoint import resolve_checkpoint

LABELS = {
    "success_rate": "grasp success (collision-free, on the named object)",
    "cr": "coverage rate (CR)",
    "cr_twin": "coverage rate, twin-aware",
    "emd": "earth mover's distance (EMD)",
    "emd_twin": "earth mover's distance, twin-aware",
    "cfr": "collision-free rate (CFR)",
    "it_s": "inference time per pair (IT, s)",
    "target_rate": "target rate",
    "confusion_rate": "confusion rate",
    "seg_iou": "segmentation IoU, named object (a segmenting checkpoint)",
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_sampler_arguments(parser)
    parser.add_argument("--split", choices=("test", "train", "all"),
                        help="scenes sorted by name: last 20 %% (test), first 80 %% (train) or all (default: test for a "
                        "Grasp-Anything-6D folder, all for clouds and frames, which are not trained on)")
    parser.add_argument("--max-pairs", type=int, metavar="K", help="evaluate only the first K scene-prompt pairs")
    parser.add_argument(
        "--labels", metavar="DIR",
        help="object masks and prompts of --data's scenes, as the viewer's Label mode saves them (lgrasp6d-viewer DATA --labels DIR)",
    )
    parser.add_argument(
        "--clouds", metavar="DIR",
        help="the scenes of a labels-only --data such as data/real-dev: a Grasp-Anything-6D folder, clouds or frames "
        "(default: its labels.json's \"clouds\", else the source its Label-mode entries name)",
    )
    parser.add_argument("--per-pair", metavar="FILE.jsonl",
                        help="also write one JSON line per pair (scene, object, prompt, delivered and raw metrics, grounding), "
                        "then one per absent prompt (\"absent\": true)")
    parser.add_argument("--absent-prompts", type=int, default=0, metavar="K",
                        help="also ground K prompts per scene that name objects it does not have (drawn from the other "
                        "scenes' prompts, seeded by --seed) and report how often each kind is flagged as not found")
    parser.add_argument(
        "--fine-grained",
        action="store_true",
        help="only scenes with a same-category distractor (two prompts ending in the same noun)",
    )
    add_executor_arguments(parser, "workers scoring the pairs", "the metrics are those of one process either way")


def run(args: argparse.Namespace) -> int:
    if args.absent_prompts < 0:
        raise LGrasp6DError(f"--absent-prompts must be >= 0, got {args.absent_prompts}")
    if args.max_pairs is not None and args.max_pairs < 1:
        raise LGrasp6DError(f"--max-pairs must be >= 1, got {args.max_pairs}")
    request = request_from_args(args)
    dataset = open_scenes(args.data, labels=args.labels, clouds=args.clouds)
    if isinstance(dataset, SourceDataset) and dataset.labels_root is None:
        raise LGrasp6DError(f"{dataset.root} ({dataset.kind}) has no labels, and eval needs each scene's object masks and prompts: "
                            f"make them in the viewer's Label mode (lgrasp6d-viewer {dataset.root} --labels DIR) and pass --labels DIR")
    split = args.split or ("all" if isinstance(dataset, SourceDataset) else "test")
    pipeline = pipeline_from_args(args)
    pipeline.plan(replace(request, prompt="x"))  # bad settings fail before the first pair, not after a progress bar
    workers = None
    if uses_workers(args):
        workers = EvalWorkers(str(resolve_checkpoint(args.checkpoint)), open_scenes, (args.data,),
                              (("labels", args.labels), ("clouds", args.clouds)), args.executor, args.workers,
                              args.ray_address, args.device)
    result = evaluate(pipeline.detector, dataset, split=split, request=request, max_pairs=args.max_pairs,
                      fine_grained=args.fine_grained, pipeline=pipeline, absent_prompts=args.absent_prompts,
                      workers=workers)
    if args.absent_prompts and pipeline.grounder is None:
        print("lgrasp6d eval: --absent-prompts needs a checkpoint with a grounding matcher (lgrasp6d train-matcher); "
              "this one has none, so nothing is grounded", file=sys.stderr)
    if args.per_pair:
        write_per_pair(result, args.per_pair)
    if args.json:
        print(json.dumps(result.to_dict()))
        return 0
    if result.pairs == 0:
        reasons = ", ".join(f"{v} {k.replace('_', ' ')}" for k, v in result.skipped_scenes.items() if v)
        print(f"no scene-prompt pairs in the {split} split of {args.data} (scenes skipped: {reasons or 'none'})", file=sys.stderr)
    s = result.settings
    width = max(len(v) for v in LABELS.values())
    form = f"NPG {s['guidance']} w = {s['w']:g}" + ("" if s["w_neg"] is None else f", w_neg = {s['w_neg']:g}")
    print(f"{'guidance':<{width}}  {form if s['npg'] else 'none (plain conditional)'}")
    how = "raw samples only (--raw)" if s["raw_only"] else (
        f"K = {s['oversample']}, repair {'on' if s['repair'] else 'off'}, ranked by {s['evaluator'] or 'support'}")
    print(f"{'delivery':<{width}}  {how}")
    print(f"{'pairs':<{width}}  {result.pairs}")
    print(f"{'':<{width}}  {'delivered':>9}  {'raw':>9}")
    for key in LABELS:
        cells = ["n/a" if m[key] is None else f"{m[key]:.4f}" for m in (result.metrics, result.raw)]
        print(f"{LABELS[key]:<{width}}  {cells[0]:>9}  {cells[1]:>9}  ({result.pairs_per_metric[key]} pairs)")
    sizes = result.by_size()
    if sizes["small"]["pairs"] and sizes["large"]["pairs"]:
        print(f"target rate by object size (small: under {SMALL_OBJECT_POINTS} points), delivered / raw: " + ", ".join(
            f"{k} {v['target_rate']:.3f} / {v['raw_target_rate']:.3f} ({v['pairs']} pairs)" for k, v in sizes.items()))
    a = result.abstention
    if a is not None:
        share = lambda v: "n/a" if v is None else f"{v:.3f}"  # noqa: E731
        print(f"grounding: {a['present']} present prompts, correct {share(a['present_correct'])}, flagged "
              f"{share(a['present_flagged'])}; {a['absent']} absent prompts, flagged {share(a['absent_flagged'])}")
    for name, coll in (("delivered", result.collisions), ("raw", result.raw_collisions)):
        if coll:
            print(f"collisions, {name}: " + ", ".join(f"{k} {v:.3f}" for k, v in coll.items()))
    return 0


def write_per_pair(result, path: str) -> Path:
    """Each pair's record, then each absent prompt's grounding, as JSON lines (written whole, then renamed)."""
    lines = [json.dumps(r) for r in result.per_pair] + [json.dumps({**r, "absent": True}) for r in result.absent_records]
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".part")
    tmp.write_text("".join(line + "\n" for line in lines))
    tmp.replace(out)
    return out
