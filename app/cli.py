"""``lgrasp6d``: one subcommand per job. Each lives in ``app/commands/<name>.py`` and is imported only when run."""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from app.signals import restore_interrupt
from model.errors import LGrasp6DError
from model.threads import apply_process_policy

# name -> one-line help; the module app.commands.<name> provides add_arguments(parser) and run(args) -> int
COMMANDS: dict[str, str] = {
    "info": "summarise a dataset, a folder of clouds or RGB-D frames (and their labels) and list problems",
    "cloud-stats": "point-cloud statistics (extent, density, background plane, relief, edges, colour) of folders side by side",
    "synth": "generate synthetic cluttered scenes with analytic grasps",
    "train": "train the LGrasp6D diffusion model on a Grasp-Anything-6D folder",
    "pretrain-encoder": "train the scene encoder's sa2 level and the segmentation head with the dense segmentation loss (cheap on a CPU)",
    "sample": "detect grasps for a prompt in one scene (checked, repaired, ranked; --raw for the plain samples)",
    "eval": "evaluate a checkpoint: grasp success, CR/EMD (reference and twin-aware), CFR, IT, target and confusion rates, delivered and raw",
    "train-evaluator": "train the learned grasp evaluator on a checkpoint's own samples and store it in the checkpoint",
    "train-matcher": "train the grounding matcher (which object a prompt names, or none) and store it in the checkpoint",
    "convert-checkpoint": "convert a checkpoint of the reference implementation into ours",
    "tables": "the model card's evaluation tables (main, sampling steps, guidance scale, fine-grained)",
    "analyze-npg": "t-SNE of grasps sampled per object with and without negative prompt guidance",
    "render": "render a scene's points and gripper markers (camera and side view) to a PNG",
    "lift": "lift Grasp-Anything 2D grasps to 6-DoF, filter them and fill the review store",
    "review": "accept or reject grasps in a review store (what the viewer's Annotate mode does); --init imports a Grasp-Anything-6D dataset's own grasps",
    "plant-noise": "a copy of a Grasp-Anything-6D folder with 6-D grasp-label errors planted, the truth kept (to measure a review queue)",
    "export": "export the accepted grasps as a Grasp-Anything-6D folder with review.json",
    "reach": "check which grasps the KUKA iiwa (or your arm) can reach, with IK (pink)",
    "serve": "the REST API and dashboard (FastAPI + uvicorn)",
}


def _module(name: str):
    return importlib.import_module(f"app.commands.{name.replace('-', '_')}")


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The parser; only the ``only`` subcommand's module is imported, so start-up stays fast."""
    parser = argparse.ArgumentParser(prog="lgrasp6d", description="LGrasp6D Studio: language-driven 6-DoF grasp detection.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, help_text in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        if only == name:
            _module(name).add_arguments(p)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point: exit 0 on success, 2 on a user error (bad path, bad argument, bad file)."""
    restore_interrupt()  # a command started with `&` from a script still stops on Ctrl+C / kill -INT
    argv = sys.argv[1:] if argv is None else argv
    command = next((a for a in argv if not a.startswith("-")), None)
    parser = build_parser(command if command in COMMANDS else None)
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    apply_process_policy()  # numpy on one thread, torch on the free cores (model/threads.py)
    try:
        return int(_module(args.command).run(args) or 0)
    except LGrasp6DError as exc:
        print(f"lgrasp6d {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"lgrasp6d {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # output piped into `head` and the like: stop quietly, as Unix tools do
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    sys.exit(main())
