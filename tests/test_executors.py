"""Executors: equal results in task order, failures become rows, dead workers are contained."""

from __future__ import annotations

import os

import pytest

from pipelines.executors import Task, run_tasks


def square(x: int) -> dict:
    return {"x": x, "square": x * x, "pid": os.getpid()}


def fail(x: int) -> dict:
    raise ValueError(f"bad input {x}")


def die(x: int) -> dict:
    os._exit(7)  # the worker process dies without a Python exception


def worker_settings() -> dict:
    import dask

    return {"trim": os.environ.get("MALLOC_TRIM_THRESHOLD_"),
            "profile": dask.config.get("distributed.worker.profile.enabled"),
            "openblas": os.environ.get("OPENBLAS_NUM_THREADS")}


def tasks():
    return [Task(f"t{x}", square, {"x": x}) for x in range(5)] + [Task("bad", fail, {"x": 9})]


def strip(results):
    return [(r.key, r.ok, None if r.value is None else r.value["square"], r.error)
            for r in results]


@pytest.mark.parametrize("executor", ["serial", "processes", "dask"])
def test_every_executor_gives_the_same_results_in_order(executor):
    results = run_tasks(tasks(), executor=executor, workers=2, progress=False)
    assert strip(results) == strip(run_tasks(tasks(), executor="serial", progress=False))
    assert [r.key for r in results] == ["t0", "t1", "t2", "t3", "t4", "bad"]
    bad = results[-1]
    assert not bad.ok and "ValueError: bad input 9" in bad.error
    if executor != "serial":  # the work really left this process
        assert all(r.value["pid"] != os.getpid() for r in results if r.ok)


def test_a_dying_worker_fails_only_its_task():
    work = [Task("a", square, {"x": 2}), Task("dies", die, {"x": 0}), Task("b", square, {"x": 3})]
    results = run_tasks(work, executor="processes", workers=1, progress=False)
    assert [r.ok for r in results] == [True, False, True]
    assert "died" in results[1].error and results[2].value["square"] == 9


def test_bad_executor_arguments_are_refused():
    from eventkit.errors import EventkitError

    with pytest.raises(EventkitError, match="--executor"):
        run_tasks(tasks(), executor="threads")
    with pytest.raises(EventkitError, match="--scheduler"):
        run_tasks(tasks(), executor="serial", scheduler="tcp://127.0.0.1:1")


def test_local_dask_workers_keep_glibc_trimming_and_skip_the_profiler():
    """Dask's defaults (trim freed memory at 64 kB, profile every task) slowed a replay by a
    quarter; our LocalCluster's workers run without them and keep Dask's one-thread BLAS."""
    [result] = run_tasks([Task("env", worker_settings)], executor="dask", workers=1,
                         progress=False)
    assert result.ok, result.error
    assert result.value == {"trim": None, "profile": False, "openblas": "1"}


def test_dask_runs_on_a_given_scheduler():
    from distributed import LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                      dashboard_address=None, host="127.0.0.1") as cluster:
        results = run_tasks(tasks(), executor="dask", scheduler=cluster.scheduler_address,
                            progress=False)
    assert strip(results) == strip(run_tasks(tasks(), executor="serial", progress=False))
    assert all(r.value["pid"] != os.getpid() for r in results if r.ok)


def test_an_unreachable_scheduler_is_one_line_that_says_what_to_do(capsys, tmp_path,
                                                                    short_recording):
    import time

    from eventkit.cli import main

    start = time.perf_counter()
    with pytest.raises(SystemExit) as exit_info:
        main(["replay", str(short_recording), "--out", str(tmp_path), "--executor", "dask",
              "--scheduler", "tcp://127.0.0.1:1"])
    err = capsys.readouterr().err.strip().splitlines()
    assert exit_info.value.code == 2
    assert len(err) == 1 and err[0].startswith("eventkit: error: --scheduler tcp://127.0.0.1:1")
    assert "dask scheduler" in err[0] and "Traceback" not in err[0]
    assert time.perf_counter() - start < 25  # gives up after 10 s, not Dask's default 30 s
    assert not list(tmp_path.iterdir())
