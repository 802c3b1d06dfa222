"""One bounded queue in front of the model: requests wait their turn or are told to come back.

A fixed number of worker threads (default 1: the detector already uses every core) take jobs from
a queue of fixed size. When the queue is full, :meth:`JobQueue.submit` raises :class:`QueueFull`
at once (the service answers 503 with ``Retry-After``), so load never grows threads or memory
without bound.
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
from typing import Any


class QueueFull(Exception):
    """The model's queue is full; retry after ``retry_after`` seconds."""

    def __init__(self, retry_after: int) -> None:
        super().__init__(f"the model is busy; retry in {retry_after} s")
        self.retry_after = retry_after


class JobQueue:
    """Model jobs run on ``workers`` threads with at most ``size`` waiting; :meth:`submit` refuses more at once."""

    def __init__(self, size: int = 8, workers: int = 1, retry_after: int = 2) -> None:
        self.size = size
        self.retry_after = retry_after
        self._q: queue.Queue = queue.Queue(maxsize=size)
        self._threads = [threading.Thread(target=self._work, daemon=True, name=f"lgrasp6d-model-{i}") for i in range(workers)]
        for t in self._threads:
            t.start()

    def submit(self, fn: Callable[[], Any]) -> tuple[Future, float]:
        """Queue ``fn``; a future for its result and the time it was queued. Raises QueueFull when full."""
        fut: Future = Future()
        queued = time.perf_counter()
        try:
            self._q.put_nowait((fn, fut))
        except queue.Full:
            raise QueueFull(self.retry_after) from None
        return fut, queued

    def pending(self) -> int:
        """Jobs waiting for a worker now (not counting the ones running), for ``/healthz``."""
        return self._q.qsize()

    def _work(self) -> None:
        while True:
            fn, fut = self._q.get()
            if fut.set_running_or_notify_cancel():
                try:
                    fut.set_result(fn())
                except BaseException as exc:  # handed to the waiting request
                    fut.set_exception(exc)
            self._q.task_done()
