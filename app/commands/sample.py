"""``lgrasp6d sample``: detect grasps for one prompt in one scene; write an ``.npz`` and/or print JSON."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from model.detector import DEFAULT_DDIM_STEPS, Detector
from model.errors import LGrasp6DError
from model.ga6d_io import Dataset

REPO = Path(__file__).resolve().parents[2]
DEFAULT_CHECKPOINT = REPO / "checkpoints" / "lgrasp6d-minilm.pt"


def resolve_checkpoint(path: str | None) -> Path:
    """``--checkpoint`` or the shipped default ``checkpoints/lgrasp6d-minilm.pt``."""
    if path is not None:
        return Path(path)
    if DEFAULT_CHECKPOINT.is_file():
        return DEFAULT_CHECKPOINT
    raise LGrasp6DError(
        f"no --checkpoint given and no default checkpoint at {DEFAULT_CHECKPOINT}: "
        "train one with `lgrasp6d train` or pass --checkpoint FILE"
    )


def load_detector(checkpoint: str | None, device: str | None) -> tuple[Detector | None, str | None]:
    """The detector, or None and the reason when no ``--checkpoint`` was given and the default is unusable.

    A ``--checkpoint`` the user named that fails to load raises: that is an error, not a fallback.
    The viewer and the service still browse and review without a model.
    """
    try:
        return Detector.from_checkpoint(resolve_checkpoint(checkpoint), device=device), None
    except LGrasp6DError as exc:
        if checkpoint:
            raise
        return None, str(exc)


def add_guidance_arguments(parser: argparse.ArgumentParser) -> None:
    """``--npg`` / ``--no-npg`` into ``args.npg``; neither leaves None: the checkpoint's choice."""
    guidance = parser.add_mutually_exclusive_group()
    guidance.add_argument("--no-npg", dest="npg", action="store_false", default=None,
                          help="plain conditional model, no negative prompt guidance")
    guidance.add_argument("--npg", dest="npg", action="store_true",
                          help="negative prompt guidance (default: the checkpoint's choice, see MODEL_CARD.md)")


def add_sampler_arguments(parser: argparse.ArgumentParser) -> None:
    """Options shared by ``sample`` and ``eval``."""
    parser.add_argument("--checkpoint", help="checkpoint file (default: checkpoints/lgrasp6d-minilm.pt in the repository, if present)")
    parser.add_argument("--data", required=True, help="a Grasp-Anything-6D folder")
    parser.add_argument("--n", type=int, default=64, help="grasps per prompt (default 64)")
    parser.add_argument("--sampler", choices=("ddpm", "ddim"), default="ddim", help="ddim (default) or ddpm (all T steps)")
    parser.add_argument("--steps", type=int, help=f"sampler steps: DDIM 1..T (default {DEFAULT_DDIM_STEPS}), DDPM only T")
    parser.add_argument("--w", type=float, default=0.2, help="negative guidance scale (default 0.2)")
    add_guidance_arguments(parser)
    parser.add_argument("--seed", type=int, default=0, help="random seed: the same seed gives the same grasps")
    parser.add_argument("--device", choices=("cpu", "cuda"), help="default: cuda when available, else cpu")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_sampler_arguments(parser)
    parser.add_argument("--scene", required=True, help="scene id (a file name in pc/ without .npy)")
    parser.add_argument("--prompt", required=True, help="what to grasp, e.g. 'grasp the blue mug'")
    parser.add_argument("--negative", action="append", default=[], metavar="TEXT", help="a prompt NOT to grasp (repeatable)")
    parser.add_argument(
        "--negative-mode",
        choices=("learned", "user", "both"),
        help="negative branch: learned t~ (default without --negative), user = mean of the named "
        "negatives, both = mean of t~ and the named ones (default with --negative)",
    )
    parser.add_argument("--out", help="write poses, widths, vectors, encode_s, sample_s to this .npz")


def run(args: argparse.Namespace) -> int:
    dataset = Dataset(args.data)
    files = dataset.files(args.scene)
    if files.pc is None:
        raise LGrasp6DError(f"scene {args.scene!r} has no point cloud (pc/{args.scene}.npy) to detect grasps in")
    if not args.prompt.strip():
        raise LGrasp6DError("the prompt is empty: name the object to grasp, e.g. --prompt 'grasp the blue mug'")
    mode = args.negative_mode or ("both" if args.negative else "learned")
    detector = Detector.from_checkpoint(resolve_checkpoint(args.checkpoint), device=args.device)
    points = dataset.load_points(args.scene)
    det = detector.detect(
        points,
        args.prompt,
        n=args.n,
        sampler=args.sampler,
        steps=args.steps,
        w=args.w,
        npg=args.npg,
        negatives=args.negative,
        negative_mode=mode,
        seed=args.seed,
    )
    if args.out:
        det.save_npz(args.out)
    if args.json:
        print(json.dumps(det.to_dict()))
    else:
        where = f" -> {args.out}" if args.out else ""
        print(
            f"{len(det.widths)} grasps for {args.prompt!r} in {args.scene}{where} "
            f"(encode {det.encode_s:.3f} s, sample {det.sample_s:.3f} s, total {det.total_s:.3f} s)"
        )
    return 0
