"""``lgrasp6d review``: accept / reject grasps from a script, exactly as the viewer's Annotate mode does.

``--queue`` prints the review queue (:mod:`annotate.review.review_queue`), most doubtful first: the same
queue the Annotate panel steps through in doubt order. ``--init DATASET`` imports a Grasp-Anything-6D
dataset's own grasp files into a review store, with cloud-only doubts (``--model-opinion`` adds the
detector's; :mod:`annotate.review.ga6d_import`; idempotent and resumable, decisions kept on a re-run).
"""

from __future__ import annotations

import argparse
import getpass
import json

from annotate.review.review_queue import review_queue, store_errors_left
from app.commands.executor_options import add_executor_arguments, check_workers
from annotate.review.review_store import ACCEPTED, REJECTED, ReviewError, ReviewStore


def _indices(text: str | None) -> list[int]:
    if not text:
        return []
    try:
        return [int(p) for p in text.split(",") if p.strip()]
    except ValueError:
        raise ReviewError(f"grasp indices must be comma-separated integers, got {text!r}") from None


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--store", help="review store (review.sqlite); with --init, default DATASET/review.sqlite")
    parser.add_argument("--init", metavar="DATASET",
                        help="import the grasp files of a Grasp-Anything-6D dataset into the store (created if missing), "
                             "each grasp with its doubt; a re-run resumes and keeps every decision")
    add_executor_arguments(parser, "with --init: workers computing doubts", "the store is that of one process either way")
    parser.add_argument("--model-opinion", action="store_true",
                        help="with --init: also ask the detector (its evaluator's P(success), its own grasps nearby) and keep "
                             "those parts; fitted on planted errors they carried no weight, and they cost about 8x the "
                             "cloud-only doubt, so they are off by default")
    parser.add_argument("--checkpoint", help="with --model-opinion: the detector asked (default: the shipped one)")
    parser.add_argument("--scene", help="scene id")
    parser.add_argument("--object", type=int, help="object index")
    parser.add_argument("--accept", help="grasp indices to accept, e.g. 0,3,5")
    parser.add_argument("--reject", help="grasp indices to reject")
    parser.add_argument("--undo", action="store_true", help="take back your latest decision")
    parser.add_argument("--reviewer", default=None, help="who decides (default: the login name)")
    parser.add_argument("--json", action="store_true", help="print the object's grasps and statuses (or the queue) as JSON")
    parser.add_argument("--queue", action="store_true",
                        help="print the grasps waiting for review, most doubtful first (of --scene / --object when given)")
    parser.add_argument("--limit", type=int, help="with --queue: only the first K entries")
    parser.add_argument("--by", choices=("doubt", "scene"), default="doubt",
                        help="with --queue: most doubtful first (default), or scene by scene within bands of doubt "
                             "(fewer scene switches)")


def _print_queue(store: ReviewStore, args: argparse.Namespace) -> int:
    if args.limit is not None and args.limit < 1:
        raise ReviewError(f"--limit must be at least 1, got {args.limit}")
    queue = review_queue(store, args.scene, args.object, args.limit, by=args.by)
    if args.json:
        print(json.dumps([e.to_json() for e in queue]))
        return 0
    left = store_errors_left(store, args.scene, args.object)
    print(f"{left.waiting} grasps wait for review; about {left.expected:.1f} wrong labels expected among them")
    if len(store.scenes(scored=True)) < len(store.scenes()):
        print("note: some grasps have no doubt score (lifted before doubts existed; run the same `lgrasp6d lift` "
              "again to score them, decisions are kept); they count as 0.5 each and come last")
    for e in queue:
        why = "; ".join(e.reasons) or "-"
        doubt = "     -" if e.doubt is None else f"{e.doubt:6.3f}"  # no score: lifted before doubts
        print(f"{doubt}  {e.scene}  object {e.obj}  grasp {e.idx} (row {e.row})  {why}")
    return 0


def _init(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from annotate.review.ga6d_import import import_dataset
    from annotate.review.review_store import default_store_path
    from model.io.ga6d_io import Dataset

    check_workers(args)
    path = args.store or default_store_path(args.init)
    store = ReviewStore(path, create=True)
    dataset = Dataset(args.init)
    total = sum(1 for s in dataset.scene_ids() if dataset.files(s).grasps)
    with tqdm(total=total, unit="scene", desc="review --init", disable=args.json) as bar:
        report = import_dataset(args.init, store, with_model=args.model_opinion, checkpoint=args.checkpoint,
                                workers=args.workers, progress=bar.update, executor=args.executor,
                                address=args.ray_address)
    if args.json:
        print(json.dumps({"store": str(path), **report.to_json()}))
        return 0
    print(f"{path}: {report.scenes} scenes with grasps; {report.written} imported now ({report.grasps} grasps, "
          f"{report.unscored} without a doubt score), {report.resumed} already imported and unchanged")
    for p in report.problems:
        print(f"  problem: {p['file']}: {p['reason']}")
    left = store_errors_left(store)
    print(f"{left.waiting} grasps wait for review; about {left.expected:.1f} wrong labels expected among them")
    return 0


def run(args: argparse.Namespace) -> int:
    if args.init:
        if args.accept or args.reject or args.undo or args.queue:
            raise ReviewError("--init imports only; review the queue in a separate call")
        return _init(args)
    if not args.store:
        raise ReviewError("--store is required (or --init DATASET to create one)")
    store = ReviewStore(args.store)
    reviewer = args.reviewer or getpass.getuser()
    accept, reject = _indices(args.accept), _indices(args.reject)
    if set(accept) & set(reject):
        raise ReviewError(f"grasps {sorted(set(accept) & set(reject))} are both accepted and rejected")
    if (accept or reject) and (args.scene is None or args.object is None):
        raise ReviewError("--accept / --reject need --scene and --object")
    if args.queue and (accept or reject or args.undo):
        raise ReviewError("--queue only prints the queue; decide with --accept / --reject in a separate call")
    if args.queue:
        return _print_queue(store, args)
    if args.undo:
        g = store.undo(reviewer, args.scene)
        print(f"undid {reviewer}'s latest decision: {g.scene} object {g.obj} grasp {g.idx} is now {g.status}")
    if accept:
        store.decide(args.scene, args.object, accept, ACCEPTED, reviewer)
    if reject:
        store.decide(args.scene, args.object, reject, REJECTED, reviewer)
    grasps = store.grasps(args.scene, args.object)
    if args.json:
        print(json.dumps([{"scene": g.scene, "object": g.obj, "index": g.idx, "status": g.status, "reason": g.reason} for g in grasps]))
    else:
        p = store.progress(args.scene)
        where = f"{args.scene}" if args.scene else "all scenes"
        print(f"{where}: {p['reviewed']} of {p['total']} grasps reviewed (accepted {p['accepted']}, rejected {p['rejected']}, "
              f"auto_ok {p['auto_ok']}, auto_rejected {p['auto_rejected']})")
    return 0
