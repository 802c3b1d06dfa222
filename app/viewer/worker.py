"""The viewer's one compute thread: every tab's detections, and the model loading, run on it.

torch sets up its intra-op threads once per calling thread: a fresh thread per detection cost
0.2 s each (0.28 s -> 0.48 s for DDIM-20 without NPG, measured). And once a second thread has
run torch (loading the model counts), every thread's torch work stays slower on a 2-core machine
(one scene encoding 0.21 s -> 0.30 s, measured): so the model is loaded here too
(:func:`on_worker`) and no other viewer thread computes.
"""

from __future__ import annotations

from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any, Callable, TypeVar

T = TypeVar("T")

_WORKER = ThreadPoolExecutor(max_workers=1, thread_name_prefix="lgrasp6d-detect")


def submit(fn: Callable[..., Any], *args: Any, **kwargs: Any) -> Future:
    """Queue ``fn`` on the compute thread; its future."""
    return _WORKER.submit(fn, *args, **kwargs)


def on_worker(fn: Callable[..., T], *args: Any, **kwargs: Any) -> T:
    """Run ``fn`` on the compute thread and return its result (model loading, benchmarks)."""
    return _WORKER.submit(fn, *args, **kwargs).result()
