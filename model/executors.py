"""Where a dataset job's tasks run: in this process, in worker processes on this machine, or on a Ray cluster.

A job (importing a dataset for review, lifting, evaluating) is a list of tasks, each a few scenes,
and a worker's state made once (``init``: the dataset opened, the model loaded). :func:`run_ordered`
yields each task's result **in task order** whatever executor ran it, so the caller alone writes the
store or the metrics, in order, and the bytes are those of a single process:

* ``local``: here, one task after the other;
* ``processes``: ``workers`` processes on this machine (spawned, so each loads its own model);
* ``ray``: ``workers`` Ray actors (``--ray-address`` names a running cluster; without it a local
  one is started for the job). An actor that dies (its machine lost, the process killed) costs only
  its task: the task is given to a fresh actor, up to ``retries`` times, and no result is taken twice.

At most ``in_flight`` tasks per worker are out at once, so finished results never pile up ahead of
the caller. :class:`WorkerPool` keeps the workers for several lists of tasks (``tables``: every configuration on
one set of workers, each loading the model once). A worker whose ``init`` fails with a user's error (a missing
checkpoint) hands that error back with each task, so the caller reports it as it would here. Ray is optional (``pip install "lgrasp6d[ray]"``); asking for it without it installed is
a clear error.
"""

from __future__ import annotations

import itertools
import multiprocessing as mp
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import Any

from model.errors import InputError, LGrasp6DError

EXECUTORS = ("local", "processes", "ray")
IN_FLIGHT = 3  # tasks per worker submitted ahead of the caller
RETRIES = 2  # times a task is given to a fresh Ray actor after the one running it died


def choose(executor: str | None, workers: int) -> str:
    """The executor a command runs: the one asked for, else processes for several workers, else local."""
    if executor is None:
        return "processes" if workers > 1 else "local"
    if executor not in EXECUTORS:
        raise InputError(f"--executor must be one of {', '.join(EXECUTORS)}, not {executor!r}")
    return executor


def run_ordered(tasks: Sequence[Any], work: Callable[[Any], Any], *, init: Callable[..., None] | None = None,
                init_args: tuple = (), executor: str = "local", workers: int = 1, address: str | None = None,
                retries: int = RETRIES, in_flight: int = IN_FLIGHT) -> Iterator[Any]:
    """``work(task)`` for each of ``tasks``, in order, on ``executor`` (see the module docstring).

    ``work`` and ``init`` must be module-level functions (they are sent to other processes by name);
    ``init(*init_args)`` runs once in every worker before its first task.
    """
    if workers < 1:
        raise InputError(f"--workers must be at least 1, got {workers}")
    if not tasks:
        return iter(())
    return _once(WorkerPool(init, init_args, executor=executor, workers=workers, address=address, retries=retries,
                            in_flight=in_flight), tasks, work)


def _once(pool: WorkerPool, tasks: Sequence[Any], work: Callable[[Any], Any]) -> Iterator[Any]:
    with pool:
        yield from pool.map(tasks, work)


class WorkerPool:
    """Workers whose state is made once and kept for several lists of tasks (a job of many evaluations).

    ``with WorkerPool(init, args, executor=..., workers=K) as pool: pool.map(tasks, work)`` yields each task's
    result in task order, as :func:`run_ordered` does; the workers (processes, Ray actors, or this process's
    state) are started on entry and stopped on exit, not once per list.
    """

    def __init__(self, init: Callable[..., None] | None = None, init_args: tuple = (), *, executor: str = "local",
                 workers: int = 1, address: str | None = None, retries: int = RETRIES, in_flight: int = IN_FLIGHT) -> None:
        if workers < 1:
            raise InputError(f"--workers must be at least 1, got {workers}")
        if executor not in EXECUTORS:
            raise InputError(f"--executor must be one of {', '.join(EXECUTORS)}, not {executor!r}")
        self.init, self.init_args, self.executor, self.workers = init, init_args, executor, workers
        self.address, self.retries, self.in_flight = address, retries, in_flight
        self._pool: ProcessPoolExecutor | None = None
        self._ray: Any = None
        self._ray_started = False
        self._actors: list = []
        self._remote: Any = None

    def __enter__(self) -> WorkerPool:
        try:
            if self.executor == "local":
                if self.init is not None:
                    self.init(*self.init_args)
            elif self.executor == "processes":
                self._pool = ProcessPoolExecutor(self.workers, mp_context=mp.get_context("spawn"), initializer=_guarded_init,
                                                 initargs=(self.init, self.init_args))
            else:
                self._start_ray()
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Stop the workers (a Ray cluster this pool started is shut down; one named by ``address`` is left running)."""
        if self._pool is not None:
            self._pool.shutdown(cancel_futures=True)
            self._pool = None
        if self._ray is not None:
            self._actors.clear()
            if self._ray_started:
                self._ray.shutdown()
            self._ray, self._ray_started = None, False

    def map(self, tasks: Sequence[Any], work: Callable[[Any], Any]) -> Iterator[Any]:
        """``work(task)`` for each task, results in task order, at most ``in_flight`` tasks a worker ahead."""
        if self.executor == "local":
            return (work(task) for task in tasks)
        if self.executor == "processes":
            if self._pool is None:
                raise RuntimeError("WorkerPool.map outside its with block")
            return _submit_ordered(self._pool, tasks, work, self.in_flight * self.workers)
        if self._ray is None:
            raise RuntimeError("WorkerPool.map outside its with block")
        return _dispatch(self._ray, self._remote, self._actors, tasks, work, self.init, self.init_args, self.retries,
                         self.in_flight)

    def _start_ray(self) -> None:
        try:
            import ray
        except ImportError:
            raise InputError('--executor ray needs Ray: pip install "lgrasp6d[ray]"') from None
        if not ray.is_initialized():
            if self.address:
                ray.init(address=self.address, log_to_driver=False)
            else:
                ray.init(num_cpus=self.workers, include_dashboard=False, log_to_driver=False)
            self._ray_started = True
        self._ray = ray
        self._remote = ray.remote(num_cpus=1, max_restarts=0)(_Actor)
        self._actors = [self._remote.remote(self.init, self.init_args) for _ in range(self.workers)]


def _submit_ordered(pool: ProcessPoolExecutor, tasks: Sequence[Any], work: Callable[[Any], Any], ahead: int) -> Iterator[Any]:
    todo = iter(tasks)
    window = deque(pool.submit(_call, work, t) for t in itertools.islice(todo, ahead))
    while window:
        result = window.popleft().result()
        nxt = next(todo, _END)
        if nxt is not _END:
            window.append(pool.submit(_call, work, nxt))
        yield result


_INIT_FAILED: list[LGrasp6DError] = []  # in a worker: why its state could not be made (a missing checkpoint, a bad dataset)


def _guarded_init(init: Callable[..., None] | None, init_args: tuple) -> None:
    """A worker's ``init``, after the worker thread policy (one torch thread a worker); a user's error is kept and
    raised by its tasks, so the caller sees it, not a broken pool."""
    from model.threads import apply_worker_policy

    apply_worker_policy()
    _INIT_FAILED.clear()
    if init is None:
        return
    try:
        init(*init_args)
    except LGrasp6DError as exc:
        _INIT_FAILED.append(exc)


def _call(work: Callable[[Any], Any], task: Any) -> Any:
    if _INIT_FAILED:
        raise _INIT_FAILED[0]
    return work(task)


_END = object()


class _Actor:
    """A Ray worker: its state made once by ``init``, then one task at a time."""

    def __init__(self, init: Callable[..., None] | None, init_args: tuple) -> None:
        _guarded_init(init, init_args)

    def run(self, work: Callable[[Any], Any], task: Any) -> Any:
        return _call(work, task)

    def pid(self) -> int:
        import os

        return os.getpid()


def _dispatch(ray, remote, actors: list, tasks, work, init, init_args, retries: int, in_flight: int) -> Iterator[Any]:
    """Tasks to actors (each at most ``in_flight`` ahead), results handed out in task order, a dead actor replaced."""
    pending: dict[Any, tuple[int, int, int, Any]] = {}  # object ref -> (task index, actor slot, tries, the actor)
    done: dict[int, Any] = {}
    load = [0] * len(actors)
    nxt, want = 0, 0

    def submit(index: int, slot: int, tries: int) -> None:
        pending[actors[slot].run.remote(work, tasks[index])] = (index, slot, tries, actors[slot])
        load[slot] += 1

    while want < len(tasks):
        while nxt < len(tasks) and nxt - want < in_flight * len(actors):
            slot = min(range(len(actors)), key=load.__getitem__)
            submit(nxt, slot, 0)
            nxt += 1
        ready, _ = ray.wait(list(pending), num_returns=1)
        ref = ready[0]
        index, slot, tries, actor = pending.pop(ref)
        load[slot] -= 1
        try:
            done[index] = ray.get(ref)
        except (ray.exceptions.RayActorError, ray.exceptions.WorkerCrashedError):
            if tries >= retries:
                raise
            if actors[slot] is actor:  # the first of the dead actor's tasks to fail: a fresh actor in its place
                actors[slot] = remote.remote(init, init_args)
            submit(index, slot, tries + 1)
        while want in done:
            yield done.pop(want)
            want += 1
