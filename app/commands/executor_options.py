"""The options every dataset job shares (``lift``, ``review --init``, ``eval``, ``tables``): how many workers, and
where they run (:mod:`model.executors`). Not a subcommand: the commands' modules call it, as they call
:func:`app.commands.sample.add_sampler_arguments`."""

from __future__ import annotations

import argparse

from model.errors import InputError
from model.executors import EXECUTORS


def add_executor_arguments(parser: argparse.ArgumentParser, workers_help: str, same: str = "") -> None:
    """``--workers K`` (``workers_help``), ``--executor local|processes|ray``, ``--ray-address``; ``same``: what is the
    same for any executor, said in ``--executor``'s help."""
    parser.add_argument("--workers", type=int, default=1, help=f"{workers_help} (default 1: here)")
    parser.add_argument("--executor", choices=EXECUTORS,
                        help="where the workers run (default: processes for --workers > 1)" + (f"; {same}" if same else "")
                             + '; ray needs pip install "lgrasp6d[ray]"')
    parser.add_argument("--ray-address", help="with --executor ray: a running cluster (auto or HOST:PORT; default: a local one)")


def check_workers(args: argparse.Namespace) -> None:
    """A clear error for ``--workers`` below one, before any work."""
    if args.workers < 1:
        raise InputError(f"--workers must be at least 1, got {args.workers}")


def uses_workers(args: argparse.Namespace) -> bool:
    """Whether the job runs on workers (several, or an executor other than this process), after :func:`check_workers`."""
    check_workers(args)
    return args.executor not in (None, "local") or args.workers > 1
