"""Running independent tasks serially, in a local process pool, or on Dask.

Each task is a picklable call ``fn(**kwargs)`` returning a dict (one table row). A task
that raises, or whose worker process dies, becomes a failed result carrying its error; the
other tasks are not lost. Results come back in task order whatever the executor, so tables
are identical across executors.
"""

from __future__ import annotations

import concurrent.futures as cf
import importlib
import multiprocessing
import threading
import time
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from tqdm import tqdm

from eventkit.errors import EventkitError

EXECUTORS = ("serial", "processes", "dask")

_CONNECT_TIMEOUT = "10s"
"""How long to keep trying a ``--scheduler``: a running one answers in milliseconds, and a
mistyped address should not hold the command for Dask's default 30 s."""


@dataclass(frozen=True)
class Task:
    """One unit of work: ``fn(**kwargs)``, named by ``key`` in tables and errors."""

    key: str
    fn: Callable[..., dict]
    kwargs: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class TaskResult:
    """What a task returned (``ok``) or why it failed."""

    key: str
    ok: bool
    value: dict[str, Any] | None
    error: str | None
    seconds: float


def _call(task: Task) -> TaskResult:
    start = time.perf_counter()
    try:
        value = task.fn(**task.kwargs)
        return TaskResult(task.key, True, value, None, time.perf_counter() - start)
    except Exception as e:  # noqa: BLE001 - a failed task is a row, not a crash
        if isinstance(e, EventkitError) and str(e):
            message = str(e)  # says what, where and what to do, as every command prints it
        else:
            message = f"{type(e).__name__}: {e}" if str(e) else type(e).__name__
            message += " | " + traceback.format_exc(limit=3).strip().splitlines()[-1]
        return TaskResult(task.key, False, None, message, time.perf_counter() - start)


def _failed(task: Task, why: str) -> TaskResult:
    return TaskResult(task.key, False, None, why, 0.0)


def run_serial(tasks: Sequence[Task], bar) -> list[TaskResult]:
    out = []
    for task in tasks:
        out.append(_call(task))
        bar.update(1)
    return out


class _Bar(tqdm):
    monitor_interval = 0  # no monitor thread: this process must stay single-threaded to fork


def _context(preload: Sequence[str] = ()) -> multiprocessing.context.BaseContext:
    """``fork`` while this process has one thread: ``preload`` is imported here first, so
    workers start with it imported and numba's kernels loaded (measured: each worker's first
    replay otherwise ran 3.2–4.4 s instead of 2.5–2.9 s). Else ``forkserver``, whose workers
    fork from a clean server that imported ``preload`` once (fork next to other threads can
    inherit a lock held by one of them)."""
    if threading.active_count() == 1 and "fork" in multiprocessing.get_all_start_methods():
        for name in preload:
            importlib.import_module(name)
        return multiprocessing.get_context("fork")
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(list(preload))
    return ctx


def _pool(workers: int | None, preload: Sequence[str] = ()) -> cf.ProcessPoolExecutor:
    return cf.ProcessPoolExecutor(max_workers=workers, mp_context=_context(preload))


def run_processes(tasks: Sequence[Task], workers: int | None, bar,
                  preload: Sequence[str] = ()) -> list[TaskResult]:
    """A local pool. When a worker dies every pending task of the pool is lost with it, so
    those tasks are rerun one at a time, each in a fresh process: only the task that kills
    its worker fails."""
    results: dict[int, TaskResult] = {}
    broken = []
    with _pool(workers, preload) as pool:
        futures = {pool.submit(_call, task): i for i, task in enumerate(tasks)}
        for future in cf.as_completed(futures):
            i = futures[future]
            try:
                results[i] = future.result()
                bar.update(1)
            except cf.process.BrokenProcessPool:
                broken.append(i)
    for i in sorted(broken):
        with _pool(1, preload) as pool:
            try:
                results[i] = pool.submit(_call, tasks[i]).result()
            except cf.process.BrokenProcessPool:
                results[i] = _failed(tasks[i], "worker process died")
        bar.update(1)
    return [results[i] for i in range(len(tasks))]


def _local_worker_config() -> dict:
    """Dask settings for the workers of our LocalCluster (a remote cluster keeps its own).

    Measured on a 60 s replay (docs/performance.md): Dask's default
    ``MALLOC_TRIM_THRESHOLD_=65536`` for its workers makes glibc hand freed memory back at
    once, so every window's NumPy temporaries fault their pages in again (130,000 page faults,
    +0.4–0.6 s), and its statistical profiler, sampling the task's stack every 10 ms, costs
    another 8 %. Replay's memory is bounded by the window, so neither buys anything here."""
    import dask

    environ = dict(dask.config.get("distributed.nanny.pre-spawn-environ"))
    environ.pop("MALLOC_TRIM_THRESHOLD_", None)
    return {"distributed.nanny.pre-spawn-environ": environ,
            "distributed.worker.profile.enabled": False}


def run_dask(tasks: Sequence[Task], workers: int | None, scheduler: str | None,
             bar) -> list[TaskResult]:
    """On a Dask cluster: a new LocalCluster, or the scheduler at ``scheduler``."""
    import dask
    from distributed import Client, LocalCluster, as_completed

    cluster = None
    if scheduler is None:
        with dask.config.set(_local_worker_config()):
            cluster = LocalCluster(n_workers=workers or 2, threads_per_worker=1,
                                   processes=True, dashboard_address=None, host="127.0.0.1")
    try:
        client = Client(cluster if cluster is not None else scheduler, timeout=_CONNECT_TIMEOUT)
    except (OSError, ValueError, TypeError) as e:  # ValueError: not an address, or its scheme
        if cluster is not None:
            cluster.close()
        raise EventkitError(f"--scheduler {scheduler}: cannot connect ({e}); give an "
                            "address like tcp://HOST:8786 of a scheduler started with 'dask "
                            "scheduler', or leave --scheduler out for a local cluster") from e
    try:
        futures = [client.submit(_call, t, key=f"eventkit-{i}-{t.key}", pure=False)
                   for i, t in enumerate(tasks)]
        index = {f.key: i for i, f in enumerate(futures)}
        results: dict[int, TaskResult] = {}
        for future in as_completed(futures):
            i = index[future.key]
            try:
                results[i] = future.result()
            except Exception as e:  # noqa: BLE001 - e.g. KilledWorker
                results[i] = _failed(tasks[i], f"{type(e).__name__}: {e}")
            bar.update(1)
        return [results[i] for i in range(len(tasks))]
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def run_tasks(tasks: Sequence[Task], *, executor: str = "serial", workers: int | None = None,
              scheduler: str | None = None, progress: bool | None = None,
              desc: str = "tasks", preload: Sequence[str] = ()) -> list[TaskResult]:
    """Run ``tasks`` on the chosen executor; results in task order.

    ``preload``: modules the process pool's workers should start with (imported once).
    """
    if executor not in EXECUTORS:
        raise EventkitError(f"--executor {executor}: choose one of {', '.join(EXECUTORS)}")
    if workers is not None and workers < 1:
        raise EventkitError(f"--workers {workers}: must be at least 1")
    if scheduler is not None and executor != "dask":
        raise EventkitError("--scheduler needs --executor dask")
    with _Bar(total=len(tasks), desc=desc, unit="task",
              disable=None if progress is None else not progress) as bar:
        if executor == "serial":
            return run_serial(tasks, bar)
        if executor == "processes":
            return run_processes(tasks, workers, bar, preload)
        return run_dask(tasks, workers, scheduler, bar)
