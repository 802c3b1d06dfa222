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
the caller. Ray is optional (``pip install "lgrasp6d[ray]"``); asking for it without it installed is
a clear error.
"""

from __future__ import annotations

import itertools
import multiprocessing as mp
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import Any

from model.errors import InputError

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
    if executor == "local":
        return _local(tasks, work, init, init_args)
    if executor == "processes":
        return _processes(tasks, work, init, init_args, workers, in_flight)
    if executor == "ray":
        return _ray(tasks, work, init, init_args, workers, address, retries, in_flight)
    raise InputError(f"--executor must be one of {', '.join(EXECUTORS)}, not {executor!r}")


def _local(tasks, work, init, init_args) -> Iterator[Any]:
    if init is not None:
        init(*init_args)
    for task in tasks:
        yield work(task)


def _processes(tasks, work, init, init_args, workers: int, in_flight: int) -> Iterator[Any]:
    todo = iter(tasks)
    with ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"), initializer=init, initargs=init_args) as pool:
        window = deque(pool.submit(work, t) for t in itertools.islice(todo, in_flight * workers))
        while window:
            result = window.popleft().result()
            nxt = next(todo, _END)
            if nxt is not _END:
                window.append(pool.submit(work, nxt))
            yield result


_END = object()


class _Actor:
    """A Ray worker: its state made once by ``init``, then one task at a time."""

    def __init__(self, init: Callable[..., None] | None, init_args: tuple) -> None:
        if init is not None:
            init(*init_args)

    def run(self, work: Callable[[Any], Any], task: Any) -> Any:
        return work(task)

    def pid(self) -> int:
        import os

        return os.getpid()


def _ray(tasks, work, init, init_args, workers: int, address: str | None, retries: int, in_flight: int) -> Iterator[Any]:
    try:
        import ray
    except ImportError:
        raise InputError('--executor ray needs Ray: pip install "lgrasp6d[ray]"') from None
    started = False
    if not ray.is_initialized():
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
        started = True
    try:
        remote = ray.remote(num_cpus=1, max_restarts=0)(_Actor)
        actors = [remote.remote(init, init_args) for _ in range(workers)]
        yield from _dispatch(ray, remote, actors, tasks, work, init, init_args, retries, in_flight)
    finally:
        if started:
            ray.shutdown()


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
