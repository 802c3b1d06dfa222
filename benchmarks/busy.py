"""Other load on the machine, on purpose: ``busy(k)`` runs ``k`` processes that each keep one core busy.

A user's laptop always has something else running (a browser, a build, a second training job); the
benchmarks' ``--busy K`` measures what the product does then. Each process is a fresh interpreter
spinning in plain Python (one thread, no memory traffic to speak of) until the ``with`` block ends;
they are killed and reaped on the way out, an exception included, so a failed benchmark leaves no
load behind.
"""

from __future__ import annotations

import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager

_SPIN = "while True:\n    pass\n"


@contextmanager
def busy(k: int, settle_s: float = 0.5) -> Iterator[int]:
    """Keep ``k`` cores busy inside the block (``k = 0``: nothing); yields ``k``. ``settle_s``: let the
    processes start spinning before the block's measurements begin."""
    if k < 0:
        raise ValueError(f"--busy takes a number of processes >= 0, got {k}")
    procs: list[subprocess.Popen] = []
    try:
        for _ in range(k):
            procs.append(subprocess.Popen([sys.executable, "-c", _SPIN], stdin=subprocess.DEVNULL))
        if k:
            time.sleep(settle_s)
        yield k
    finally:
        for p in procs:
            p.kill()
        for p in procs:
            p.wait()

