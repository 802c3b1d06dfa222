"""``lgrasp6d tables --checkpoint CKPT --data DIR [--split all] [--max-pairs K] [--out FILE.md]``: the model card's tables."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from tqdm import tqdm

from app.commands.executor_options import add_executor_arguments, uses_workers
from model.sampling.default_checkpoint import resolve_checkpoint
from model.io.atomic import write_atomic
from model.sampling.detector import Detector
from model.io.ga6d_io import Dataset
from model.evaluation.evaluate import EvalWorkers
from model.evaluation.report_tables import TABLES, markdown, run_all


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--checkpoint", default=None, help="checkpoint (default: the shipped one)")
    parser.add_argument("--data", required=True, help="a held-out Grasp-Anything-6D folder (e.g. lgrasp6d synth --seed 2)")
    parser.add_argument("--split", choices=("test", "train", "all"), default="all", help="pairs to use (default all: the folder is held out)")
    parser.add_argument("--max-pairs", type=int, default=None, metavar="K", help="first K scene-prompt pairs only")
    parser.add_argument("--only", action="append", choices=tuple(TABLES), help="just these tables (repeatable)")
    parser.add_argument("--device", choices=("cpu", "cuda"), default="cpu")
    parser.add_argument("--out", help="write the Markdown tables here (and FILE.json beside it)")
    add_executor_arguments(parser, "workers scoring the pairs, one set for the whole job", "the tables are those of one process either way")


def run(args: argparse.Namespace) -> int:
    detector = Detector.from_checkpoint(resolve_checkpoint(args.checkpoint), device=args.device)
    dataset = Dataset(args.data)

    def show(run, res):
        keys = ("success_rate", "cr_twin", "cfr", "target_rate", "confusion_rate", "it_s")
        tqdm.write(f"[{run.table}] {run.label}: delivered " + json.dumps({k: res.get(k) for k in keys})
                   + " raw " + json.dumps({k: res["raw"].get(k) for k in keys}) + f" pairs {res['pairs']}", file=sys.stderr)

    workers = None
    if uses_workers(args):
        workers = EvalWorkers(str(resolve_checkpoint(args.checkpoint)), Dataset, (args.data,), (), args.executor,
                              args.workers, args.ray_address, args.device)
    results = run_all(detector, dataset, args.split, args.max_pairs, set(args.only or []) or None, on_result=show,
                      workers=workers, progress=sys.stderr.isatty())
    text = markdown(results)
    print(text)
    if args.out:
        out = Path(args.out)
        write_atomic(out, lambda fh: fh.write(text.encode()))
        payload = [{"table": r.table, "label": r.label, **res} for r, res in results]
        for p in payload:
            p.pop("per_pair", None)
        write_atomic(out.with_suffix(".json"), lambda fh: fh.write(json.dumps(payload, indent=1).encode()))
    return 0
