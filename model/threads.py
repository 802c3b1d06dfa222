"""How many threads a detection's stages use, chosen each time from the load other processes put on the machine.

Measured on 2 cores (the pipeline on the demo scenes, medians; the table is in docs/latency.md):

* **numpy/scipy BLAS: one thread, always.** The checks, the repair and the grounding run small
  numpy products between torch stages; OpenBLAS then keeps its own threads spinning, and torch's
  next stage ran 30 % slower beside them (a further prompt 0.32 s -> 0.24 s with BLAS at one
  thread; a second sampling round 80 ms -> 45 ms).
* **torch intra-op: the cores nobody else is using, at least one.** Quiet, two threads beat one
  (further prompt 0.24 s against 0.41 s). With one other busy process, two threads collapse
  (0.77 s: a thread of the team waits for a core the other process holds, at every one of a
  step's barriers) while one thread keeps its quiet speed (0.38 s). So each detection reads the
  load of the last second (:class:`LoadMonitor`, from ``/proc/stat`` less this process's own
  CPU time) and sets the thread count for its torch stages (scene encoding, sampling, the
  evaluator) before it starts.
* **OpenMP waiting stays active** (the default): ``OMP_WAIT_POLICY=PASSIVE`` cost 10-15 % on a
  quiet machine and is not needed once a loaded machine gets one thread. **Inter-op: one
  thread**; nothing in the product runs torch ops concurrently.

Override: ``LGRASP6D_THREADS=N`` fixes torch's thread count (``auto``, the default, follows the
load); under ``auto`` a set ``OMP_NUM_THREADS`` is the most torch is given (parallel evaluations
started with ``OMP_NUM_THREADS=1`` stay on one thread each). A worker of a dataset job's pool
(:func:`apply_worker_policy`) runs torch on one thread: the workers split the cores. Where ``/proc/stat``
is missing (not Linux) the policy uses every core, as torch does. :func:`fixed_threads` pins a block's
count for figures that must not depend on the load (a prompt's embedding, the doubt scores a lift stores).
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
import sys
import threading
import time
from collections import deque

ENV = "LGRASP6D_THREADS"
SAMPLE_S = 0.25  # how often the monitor reads the load
WINDOW_S = 1.0  # the load a detection is sized for: the last second's
_TICK = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100


def cores() -> int:
    """The cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # not Linux
        return os.cpu_count() or 1


def _busy_ticks() -> int | None:
    """The busy time so far of the cores this process may run on (``/proc/stat``'s ``cpuN`` lines: all but idle and
    iowait), clock ticks; None where unreadable. Other cores' load (a container's neighbours) does not count."""
    try:
        allowed = os.sched_getaffinity(0)
        with open("/proc/stat", "rb") as f:
            lines = [ln.split() for ln in f if ln.startswith(b"cpu") and ln[3:4].isdigit()]
    except (OSError, AttributeError):
        return None
    total = 0
    for fields in lines:
        if int(fields[0][3:]) in allowed:
            values = [int(v) for v in fields[1:9]]
            total += sum(values) - values[3] - values[4]
    return total if lines else None


def _own_s() -> float:
    t = os.times()
    return t.user + t.system


class LoadMonitor:
    """Samples, every :data:`SAMPLE_S`, how many cores other processes keep busy; :meth:`others` reads the last second."""

    def __init__(self) -> None:
        self._readings: deque[tuple[float, int, float]] = deque()
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None
        self.available = _busy_ticks() is not None

    def _read(self) -> None:
        busy = _busy_ticks()
        if busy is None:
            return
        now = time.monotonic()
        with self._lock:
            self._readings.append((now, busy, _own_s()))
            while len(self._readings) > 2 and now - self._readings[1][0] >= WINDOW_S:
                self._readings.popleft()

    def _loop(self) -> None:
        while True:
            self._read()
            time.sleep(SAMPLE_S)

    def start(self) -> None:
        """Begin sampling on a daemon thread (once)."""
        if self._thread is None and self.available:
            self._read()
            self._thread = threading.Thread(target=self._loop, daemon=True, name="lgrasp6d-load")
            self._thread.start()

    def others(self) -> float:
        """Cores other processes kept busy over about the last second (0 when unknown)."""
        if not self.available:
            return 0.0
        self.start()
        self._read()
        with self._lock:
            if len(self._readings) < 2:
                return 0.0
            (t0, b0, o0), (t1, b1, o1) = self._readings[0], self._readings[-1]
        if t1 - t0 < 0.05:
            return 0.0
        return max(0.0, ((b1 - b0) / _TICK - (o1 - o0)) / (t1 - t0))


_MONITOR = LoadMonitor()


def torch_threads(others: float | None = None, n_cores: int | None = None) -> int:
    """The torch thread count for a detection starting now: ``LGRASP6D_THREADS`` if set, else the free cores.

    ``others``: cores other processes use (default: :class:`LoadMonitor`'s reading); a core counts as
    free when less than half of it is taken.
    """
    fixed = os.environ.get(ENV, "auto").strip().lower()
    if fixed not in ("", "auto"):
        try:
            return max(1, int(fixed))
        except ValueError:
            raise ValueError(f"{ENV} must be a number of threads or 'auto', got {fixed!r}") from None
    n = cores() if n_cores is None else n_cores
    cap = os.environ.get("OMP_NUM_THREADS", "").strip()
    if cap.isdigit() and int(cap) > 0:  # the user bounded OpenMP for this process: never more than that
        n = min(n, int(cap))
    load = _MONITOR.others() if others is None else others
    return max(1, min(n, int(n - load + 0.5)))


def use_threads() -> int:
    """Set the calling thread's torch intra-op threads by :func:`torch_threads`; the count set."""
    import torch

    _one_interop(torch)
    n = torch_threads()
    if torch.get_num_threads() != n:
        torch.set_num_threads(n)
    return n


@contextmanager
def fixed_threads(n: int = 1) -> Iterator[None]:
    """Torch on ``n`` threads inside the block, whatever the load: for figures that must not depend on the machine
    (a float reduction split over more threads rounds differently), e.g. the doubt scores a lift stores."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(before)


_INTEROP_SET = False


def _one_interop(torch) -> None:
    """Torch's inter-op pool at one thread, once, before it starts (afterwards it stays as it is)."""
    global _INTEROP_SET
    if not _INTEROP_SET:
        _INTEROP_SET = True
        try:
            torch.set_num_interop_threads(1)
        except RuntimeError:  # inter-op work already ran in this process
            pass


_APPLIED = False


def apply_process_policy() -> None:
    """What a front end (the CLI, the viewer, the benchmarks) sets once at start: numpy/scipy BLAS on one thread, torch
    inter-op on one, the load monitor running. A program embedding the pipeline may call it too; the pipeline itself
    only sets the torch threads of the thread it runs on, per detection (:func:`use_threads`)."""
    global _APPLIED
    if _APPLIED:
        return
    _APPLIED = True
    import numpy  # noqa: F401 - threadpoolctl limits the BLAS libraries loaded: numpy's must be

    try:
        from threadpoolctl import threadpool_limits

        threadpool_limits(1, user_api="blas")
    except ImportError:  # pragma: no cover - a dependency of the package
        pass
    if "torch" in sys.modules:  # else the first detection sets it (use_threads), torch is not imported for it
        _one_interop(sys.modules["torch"])
    _MONITOR.start()


def apply_worker_policy() -> None:
    """What a worker of a job's pool (:mod:`model.executors`) sets at start: torch on one thread whatever the load, and
    the process policy. K workers split the cores between them; a worker that also took the cores it saw free would
    crowd the others (two workers at two threads each on two cores ran a lift slower than one worker)."""
    os.environ[ENV] = "1"
    apply_process_policy()
