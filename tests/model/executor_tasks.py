"""Module-level task functions for tests/model/test_executors.py (workers import them by name)."""

from __future__ import annotations

import os
from pathlib import Path

_STATE: dict = {}


def init(offset: int) -> None:
    _STATE["offset"] = offset


def square(x: int) -> int:
    return x * x + _STATE["offset"]


def square_or_die_once(task: tuple[int, str]) -> tuple[int, int]:
    """Task ``x``: its square, except that the worker running task 5 kills itself the first time (a lost machine)."""
    x, marker = task
    if x == 5 and not Path(marker).exists():
        Path(marker).write_text(str(os.getpid()))
        os._exit(1)
    return x, x * x + _STATE["offset"]


def count_init() -> None:
    _STATE["inits"] = _STATE.get("inits", 0) + 1


def who(x: int) -> tuple[int, int, int]:
    """Task ``x``: ``(x, this worker's pid, how many times its init ran)``."""
    return x, os.getpid(), _STATE["inits"]


def fail_init() -> None:
    from model.errors import LGrasp6DError

    raise LGrasp6DError("no such checkpoint: /nowhere.pt")
