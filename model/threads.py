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
started with ``OMP_NUM_THREADS=1`` stay on one thread each). Where ``/proc/stat``
is missing (not Linux) the policy uses every core, as torch does.
"""

from __future__ import annotations

import os
import threading
import time
from collections import deque

import torch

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
    """Every core's busy time so far (``/proc/stat``: all but idle and iowait), clock ticks; None where unreadable."""
    try:
        with open("/proc/stat", "rb") as f:
            fields = f.readline().split()[1:]
    except OSError:
        return None
    values = [int(v) for v in fields[:8]]
    return sum(values) - values[3] - values[4]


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
    n = torch_threads()
    if torch.get_num_threads() != n:
        torch.set_num_threads(n)
    return n


_APPLIED = False


def apply_process_policy() -> None:
    """What a front end sets once at start: numpy/scipy BLAS on one thread, torch inter-op on one, the load monitor running."""
    global _APPLIED
    if _APPLIED:
        return
    _APPLIED = True
    try:
        from threadpoolctl import threadpool_limits

        threadpool_limits(1, user_api="blas")
    except ImportError:  # pragma: no cover - a dependency of the package
        pass
    try:
        torch.set_num_interop_threads(1)
    except RuntimeError:  # inter-op work already ran in this process: its pool stays as it is
        pass
    _MONITOR.start()
