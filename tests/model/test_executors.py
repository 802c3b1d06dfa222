"""Where a job's tasks run: every executor hands back each task's result in task order; a killed Ray worker costs its task only."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from model.errors import InputError, LGrasp6DError
from model.executors import WorkerPool, choose, run_ordered

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the task functions' module, for the worker processes
import executor_tasks  # noqa: E402


def test_local_and_processes_give_the_results_in_task_order():
    expected = [x * x + 7 for x in range(23)]
    for executor, workers in (("local", 1), ("processes", 2)):
        out = list(run_ordered(list(range(23)), executor_tasks.square, init=executor_tasks.init, init_args=(7,),
                               executor=executor, workers=workers, in_flight=2))
        assert out == expected, executor


def test_the_executor_a_command_runs_and_bad_choices():
    assert choose(None, 1) == "local" and choose(None, 4) == "processes" and choose("ray", 1) == "ray"
    with pytest.raises(InputError, match="--executor"):
        choose("dask", 2)
    with pytest.raises(InputError, match="--workers"):
        list(run_ordered([1], executor_tasks.square, workers=0))


def test_a_pool_keeps_its_workers_for_several_lists_of_tasks():
    with WorkerPool(executor_tasks.count_init, executor="processes", workers=2) as pool:
        first = list(pool.map(list(range(6)), executor_tasks.who))
        second = list(pool.map(list(range(6, 13)), executor_tasks.who))
    assert [x for x, *_ in first + second] == list(range(13)), "in task order, list after list"
    pids = {pid for _, pid, _ in first + second}
    assert len(pids) <= 2 and all(inits == 1 for *_, inits in first + second), "each worker made its state once"
    with pytest.raises(RuntimeError, match="outside"):
        pool.map([1], executor_tasks.who)


@pytest.mark.parametrize("executor", ["local", "processes"])
def test_a_worker_that_cannot_load_reports_the_users_error(executor):
    with pytest.raises(LGrasp6DError, match="no such checkpoint"):
        list(run_ordered([1, 2, 3], executor_tasks.square, init=executor_tasks.fail_init, executor=executor, workers=2))


@pytest.fixture(scope="module")
def local_ray():
    ray = pytest.importorskip("ray", reason='Ray is optional: pip install -e ".[ray,test]" to run the Ray tests')
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, object_store_memory=100 * 2**20,
             runtime_env={"env_vars": {"PYTHONPATH": str(Path(__file__).resolve().parent)}})
    yield ray
    ray.shutdown()


def test_ray_gives_what_one_process_gives(local_ray):
    out = list(run_ordered(list(range(17)), executor_tasks.square, init=executor_tasks.init, init_args=(3,),
                           executor="ray", workers=2))
    assert out == [x * x + 3 for x in range(17)]


def test_a_killed_ray_worker_costs_only_its_task(local_ray, tmp_path):
    marker = tmp_path / "killed"
    tasks = [(x, str(marker)) for x in range(12)]
    out = list(run_ordered(tasks, executor_tasks.square_or_die_once, init=executor_tasks.init, init_args=(1,),
                           executor="ray", workers=2))
    assert marker.exists(), "a worker was killed mid-job"
    assert out == [(x, x * x + 1) for x in range(12)], "every task once, in order: nothing lost or doubled"
