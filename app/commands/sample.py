"""``lgrasp6d sample``: the detection pipeline for one prompt in one scene; write an ``.npz`` and/or print JSON."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from app.clouds.source_dataset import ACCEPTED, open_scenes
from model.defaults import (DEFAULT_N, DEFAULT_OVERSAMPLE, DEFAULT_SAMPLER, DEFAULT_STEPS, GUIDANCE_SCALES, MAX_GRASPS,
                            MAX_GRASPS_LARGE, MAX_OVERSAMPLE, MAX_STEPS)
from model.sampling.detector import Detector
from model.errors import LGrasp6DError
from model.sampling.default_checkpoint import resolve_checkpoint
from model.sampling.guidance import FORMS
from model.sampling.pipeline import Delivery, Pipeline
from model.sampling.plan import DetectRequest


def add_guidance_arguments(parser: argparse.ArgumentParser) -> None:
    """``--npg`` / ``--no-npg`` into ``args.npg`` (neither leaves None: the checkpoint's choice), and the form's options."""
    guidance = parser.add_mutually_exclusive_group()
    guidance.add_argument("--no-npg", dest="npg", action="store_false", default=None,
                          help="plain conditional model, no negative prompt guidance")
    guidance.add_argument("--npg", dest="npg", action="store_true",
                          help="negative prompt guidance (default: the checkpoint's choice, see MODEL_CARD.md)")
    add_form_arguments(parser)


def add_form_arguments(parser: argparse.ArgumentParser) -> None:
    """``--guidance FORM``, ``--w``, ``--w-neg``: what guidance means when it is on (None each: the checkpoint's)."""
    parser.add_argument("--guidance", choices=FORMS, metavar="FORM",
                        help=f"guidance form: {', '.join(FORMS)} (default: the checkpoint's; see model/sampling/guidance.py)")
    parser.add_argument("--w", type=float, help="the form's guidance scale (default: the checkpoint's for its form, "
                        f"else the form's own: {', '.join(f'{k} {v[0]:g}' for k, v in GUIDANCE_SCALES.items())})")
    parser.add_argument("--w-neg", type=float, help="negative strength of the composable and perp forms (default: the form's)")


def add_sampler_arguments(parser: argparse.ArgumentParser) -> None:
    """Options shared by every command that detects: one detection request (``model.sampling.pipeline.DetectRequest``)."""
    parser.add_argument("--checkpoint", help="checkpoint file (default: checkpoints/lgrasp6d-minilm.pt in the repository, if present)")
    parser.add_argument("--data", required=True, help=f"the scenes: {ACCEPTED}")
    parser.add_argument("--n", type=int, default=DEFAULT_N, help=f"grasps returned per prompt, 1..{MAX_GRASPS} (default {DEFAULT_N})")
    parser.add_argument("--allow-large-n", action="store_true",
                        help=f"allow --n up to {MAX_GRASPS_LARGE} (minutes and gigabytes of work: a batch job, not the API)")
    parser.add_argument("--sampler", choices=("ddpm", "ddim"), default=DEFAULT_SAMPLER, help="ddim (default) or ddpm (all T steps)")
    parser.add_argument("--steps", type=int, help=f"DDIM steps 1..{MAX_STEPS} (default {DEFAULT_STEPS}); DDPM runs all T")
    add_guidance_arguments(parser)
    parser.add_argument("--seed", type=int, default=0, help="random seed: the same seed gives the same grasps")
    parser.add_argument("--raw", action="store_true", help="the plain diffusion samples as drawn: no checks-based filtering, repair or ranking")
    parser.add_argument("--oversample", type=int, default=DEFAULT_OVERSAMPLE, metavar="K",
                        help=f"sample K x n candidates to deliver n from, 1..{MAX_OVERSAMPLE} (default {DEFAULT_OVERSAMPLE})")
    parser.add_argument("--no-repair", dest="repair", action="store_false", help="do not try to free colliding grasps")
    parser.add_argument("--no-grounding", dest="ground", action="store_false",
                        help="do not ground the prompt with the checkpoint's matcher: the model's own grasps, unrestricted")
    parser.add_argument("--no-evaluator", dest="evaluator", action="store_false",
                        help="rank by support even when the checkpoint carries a learned grasp evaluator")
    parser.add_argument("--device", choices=("cpu", "cuda"), help="default: cuda when available, else cpu")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def request_from_args(args: argparse.Namespace, prompt: str = "-") -> DetectRequest:
    """The detection request the shared options describe, checked against the limits every front end
    shares (model.defaults) before anything is loaded."""
    negatives = tuple(getattr(args, "negative", None) or ())
    request = DetectRequest(
        prompt=prompt, n=args.n, sampler=args.sampler, steps=args.steps, w=args.w, npg=args.npg,
        form_name=args.guidance, w_neg=args.w_neg, negatives=negatives,
        negative_mode=getattr(args, "negative_mode", None), seed=args.seed, raw=args.raw, oversample=args.oversample,
        repair=args.repair, large_n=args.allow_large_n, ground=getattr(args, "ground", True),
    )
    request.check_bounds()
    return request


def pipeline_from_args(args: argparse.Namespace) -> Pipeline:
    """The detector of ``--checkpoint`` (or the default) in a pipeline; ``--no-evaluator`` drops its evaluator."""
    detector = Detector.from_checkpoint(resolve_checkpoint(args.checkpoint), device=args.device)
    if not args.evaluator:
        detector.evaluator = None
    return Pipeline(detector)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_sampler_arguments(parser)
    parser.add_argument("--scene", required=True, help="scene id: a pc/ file name without .npy, a cloud file's stem, or a frame folder's name")
    parser.add_argument("--prompt", required=True, help="what to grasp, e.g. 'grasp the blue mug'")
    parser.add_argument("--negative", action="append", default=[], metavar="TEXT", help="a prompt NOT to grasp (repeatable)")
    parser.add_argument(
        "--negative-mode",
        choices=("learned", "user", "both"),
        help="negative branches: learned t~ (default without --negative), user = one branch per named "
        "negative, both = t~ and the named ones (default with --negative)",
    )
    parser.add_argument("--out", help="write poses, widths, vectors, checks and timings (best first) to this .npz")


def run(args: argparse.Namespace) -> int:
    dataset = open_scenes(args.data)
    files = dataset.files(args.scene)
    if files.pc is None:
        raise LGrasp6DError(f"scene {args.scene!r} has no point cloud (pc/{args.scene}.npy) to detect grasps in")
    request = request_from_args(args, args.prompt)  # checks the prompt and the bounds before the model loads
    pipeline = pipeline_from_args(args)
    points = dataset.load_points(args.scene)
    out = pipeline.run(points, request)
    if args.out:
        save_delivery(out, args.out)
    if args.json:
        print(json.dumps(delivery_json(out)))
    else:
        where = f" -> {args.out}" if args.out else ""
        kind = "raw samples" if request.raw else f"grasps ({out.passed} pass the checks)"
        print(f"{len(out.widths)} {kind} for {args.prompt!r} in {args.scene}{where} "
              f"(encode {out.timings['encode']:.3f} s, sample {out.timings['sample']:.3f} s, total {out.timings['total']:.3f} s)")
        if out.grounding is not None:
            print(out.grounding.readout(request.prompt) + ("" if out.grounding.found else ": the grasps are the model's own, unrestricted"))
    return 0


def delivery_json(out: Delivery) -> dict:
    """What ``--json`` prints: the grasps best first with their checks, the raw/delivered counts and timings."""
    return {"grasps": out.grasps(), "poses": out.poses.tolist(), "widths": out.widths.tolist(), "vectors": out.vectors.tolist(),
            "raw": out.request.raw, "candidates": int(len(out.raw.widths)), "passed": out.passed, "npg": out.npg,
            "evaluator": out.evaluator, "timings": out.timings,
            "grounding": None if out.grounding is None else out.grounding.to_json(),
            "encode_s": out.timings["encode"], "sample_s": out.timings["sample"], "total_s": out.timings["total"]}


def save_delivery(out: Delivery, path: str) -> Path:
    """The ``.npz`` other commands read grasps from: poses, widths, vectors (best first), their checks, timings."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    v = out.verdicts
    with open(path, "wb") as fh:  # a file object: numpy must not append ".npz" to the name
        np.savez(fh, poses=out.poses, widths=out.widths, vectors=out.vectors, collision=v.collides, held_points=v.held,
                 passed=v.passed, score=v.score, repair=np.array(v.repair, dtype=str),
                 encode_s=np.float64(out.timings["encode"]), sample_s=np.float64(out.timings["sample"]),
                 total_s=np.float64(out.timings["total"]))
    return path
