"""One engine for the many-motion commands (``batch``, ``bench accuracy``): Dask (``dask.distributed``).

:func:`run_all` applies a module-level function to every item and yields the results in input order, with a
progress bar. ``jobs=1`` without a scheduler runs in this process (no cluster to start); ``jobs=N`` starts a
:class:`~dask.distributed.LocalCluster` of N single-threaded worker processes on 127.0.0.1; ``scheduler=
"tcp://host:8786"`` uses an existing cluster (started by ``dask scheduler`` / ``dask worker``,
dask-jobqueue or dask-kubernetes): its workers need this package installed and the input files at the same
paths.

The local cluster's worker processes are forked from a ``multiprocessing`` forkserver that has imported the
task's module (and ``preload``) once: a worker starts with the analysis code loaded instead of importing it
(≈ 2 CPU-s per worker), and a second cluster in the same command reuses the server.
"""

from __future__ import annotations

import logging
import math
import multiprocessing
import os
import warnings
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import Any

from .errors import ConfigError
from .preload import VARIABLE as PRELOAD_VARIABLE
from .preload import import_paused

CONNECT_TIMEOUT_S = 10.0


def default_jobs() -> int:
    """Worker processes by default: the CPU cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


# Dask's pre-spawn-environ for numpy: one BLAS thread per worker process (one worker per core)
SINGLE_THREADED_BLAS = {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}


def start_forkserver(preload: Sequence[str]) -> None:
    """Start the ``multiprocessing`` forkserver of the local workers, importing Dask and ``preload``.

    Started first, its imports (≈ 1.4 CPU-s on a quiet machine) run while this process imports Dask and starts
    the scheduler; it makes them with the garbage collector paused (:mod:`.preload`). Its environment is the workers':
    single-threaded BLAS, which numpy reads when it is imported there. A server already running (an earlier
    cluster of this process) is kept.
    """
    from multiprocessing import forkserver

    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload([import_paused.__module__])  # which imports those named in PRELOAD_VARIABLE
    environ = {**SINGLE_THREADED_BLAS, PRELOAD_VARIABLE: ",".join(["distributed", *preload])}
    saved = {key: os.environ.get(key) for key in environ}
    os.environ.update(environ)
    try:
        forkserver.ensure_running()
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


def worker_modules(function: Callable[..., Any], preload: Sequence[str] = ()) -> list[str]:
    """What the local workers of :func:`run_all` ``(function, ..., preload=preload)`` start with imported."""
    return [name for name in (function.__module__, *preload) if name != "__main__"]


def prestart(function: Callable[..., Any], jobs: int, scheduler: str | None = None, preload: Sequence[str] = ()) -> None:
    """Start now the forkserver of the local cluster that :func:`run_all` ``(function, items, jobs=jobs,
    scheduler=scheduler, preload=preload)`` (``items`` not empty) will start; nothing when it will not start one.

    The forkserver's imports are the critical path of a cluster's start: its workers start their first task
    when they are done (≈ 1.7 CPU-s). A command that calls this before its own imports (numpy, its config, tqdm:
    ≈ 0.17 CPU-s) and its preparation overlaps them with the forkserver's; :func:`run_all` then finds the server
    running (:func:`start_forkserver`).
    """
    if jobs > 1 and not scheduler:
        start_forkserver(worker_modules(function, preload))


def local_worker_config() -> dict[str, Any]:
    """Dask settings of the local cluster's workers, for many short CPU-bound tasks.

    * Forked from the forkserver of :func:`start_forkserver` (Dask's default is to spawn a fresh interpreter
      that imports everything again).
    * No statistical profiler: the worker samples every thread's stack every 10 ms for the dashboard, which this
      cluster does not serve (≈ 5 % of a worker's CPU on ``batch``).
    * No ``MALLOC_TRIM_THRESHOLD_`` (Dask sets 64 KiB to return memory to the OS early): glibc then also stops
      raising its mmap threshold, so every array above 128 KiB (a trajectory, a Jacobian stack) is a fresh
      mmap and page faults — twice the page faults of the same analyses in one process (measured: 918 k vs
      481 k for 40 bags, +1.3 s of system time). The tasks here are short and leave nothing behind.
    * Housekeeping of the scheduler, the nannies and the workers at a slower pace (``LOCAL_HOUSEKEEPING``): each
      Dask server checks its event loop every 20 ms, each worker reads its memory every 100 ms (and each nanny its
      worker's), and every server samples the system every 500 ms, each wake-up taking the GIL from the task's
      thread. At Dask's pace this process used 3.4 CPU-s and each worker 1.35 CPU-s besides its tasks per 100 s
      of a 40-bag batch (load 15); at this pace 1.1 and 0.42. Nothing here reads these samples: no dashboard,
      no memory limit near (a task needs ~0.3 GB).
    An existing cluster (``--scheduler``) keeps its own settings.
    """
    import dask
    import distributed  # noqa: F401 - registers the distributed.* defaults

    environ = {key: value for key, value in dask.config.get("distributed.nanny.pre-spawn-environ").items()
               if key != "MALLOC_TRIM_THRESHOLD_"}
    return {"distributed.worker.profile.enabled": False, "distributed.nanny.pre-spawn-environ": environ,
            "distributed.worker.multiprocessing-method": "forkserver", **LOCAL_HOUSEKEEPING}


# The local cluster's housekeeping intervals (Dask's defaults: 20 ms, 100 ms, 500 ms), see local_worker_config
LOCAL_HOUSEKEEPING = {"distributed.admin.tick.interval": "1s", "distributed.worker.memory.monitor-interval": "1s",
                      "distributed.admin.system-monitor.interval": "2s"}


@contextmanager
def dask_client(jobs: int, scheduler: str | None = None, preload: Sequence[str] = ()) -> Iterator[Any]:
    """A Dask client on ``scheduler``, or on a local cluster of ``jobs`` worker processes (closed on exit) that
    start with the modules ``preload`` imported."""
    if not scheduler:
        start_forkserver(preload)
    import_paused(["dask.distributed"])  # this process's Dask imports, collector paused as the workers' (.preload)
    import dask
    from dask.distributed import Client, LocalCluster

    if scheduler:
        try:
            client = Client(scheduler, timeout=CONNECT_TIMEOUT_S)
        except (OSError, TimeoutError, ValueError) as err:
            msg = f"cannot connect to the Dask scheduler {scheduler}: {str(err).splitlines()[0] if str(err) else type(err).__name__}"
            raise ConfigError(msg) from err
        try:
            yield client
        finally:
            client.close()
        return
    # the scheduler's HTTP endpoints (health checks) move to a free port when 8787 is taken: nothing to report
    warnings.filterwarnings("ignore", message="Port 8787 is already in use", category=UserWarning)
    # Dask's own logs only at CRITICAL: a task's exception reaches the caller through its future and a lost worker
    # as KilledWorker, while at ERROR the workers log a heartbeat that raced the scheduler's close on exit
    # ("Failed to communicate with scheduler during heartbeat", a traceback on the user's terminal, seen once in
    # a fresh-clone test run of `batch --jobs 2`)
    with dask.config.set(local_worker_config()):  # read by the nannies when they are made
        cluster = LocalCluster(n_workers=jobs, threads_per_worker=1, processes=True, host="127.0.0.1",
                               scheduler_port=0, dashboard_address=None, silence_logs=logging.CRITICAL)
    try:
        with Client(cluster) as client:
            yield client
    finally:
        cluster.close()


def run_all(
    function: Callable[..., Any],
    items: Sequence[Any],
    *args: Any,
    jobs: int = 1,
    scheduler: str | None = None,
    desc: str = "",
    unit: str = "motion",
    on_error: Callable[[Any, BaseException], Any] | None = None,
    preload: Sequence[str] = (),
    cost: Callable[[Any], float] | None = None,
    per_task: int = 1,
) -> Iterator[Any]:
    """``function(item, *args)`` for every item, yielded in the order of ``items`` as soon as possible.

    ``function`` must be importable by the workers (a module-level function of an installed package). An
    exception it raises (or the loss of its worker) is passed to ``on_error(item, exception)``, whose return
    value takes the result's place; without ``on_error`` it propagates. The local cluster's workers start with
    ``function``'s module and the modules ``preload`` imported (what ``function`` imports when it first runs).
    ``cost(item)``, an estimate of an item's run time, orders the work on a cluster: the costliest items run
    first, so that the run ends on short ones and the workers finish together (the results still come in the
    order of ``items``). On a cluster up to ``per_task`` items make one Dask task (:func:`task_items`), for
    short items (a task costs ~12 ms of CPU besides its work); the loss of a worker then fails every item of its
    task.
    """
    if jobs < 1:
        msg = f"--jobs must be >= 1, got {jobs}"
        raise ConfigError(msg)
    if not items:
        return
    from .progress import progress_bar  # tqdm: not before a command's prestart

    with progress_bar(len(items), desc, unit) as bar:
        if jobs == 1 and not scheduler:
            import_paused(worker_modules(function, preload))
            for item in items:
                result = _result_or_error(lambda item=item: function(item, *args), item, on_error)
                bar.update(1)
                yield result
            return
        with dask_client(min(jobs, len(items)), scheduler, worker_modules(function, preload)) as client:
            order = sorted(range(len(items)), key=lambda k: -cost(items[k])) if cost else range(len(items))
            tasks = task_items(order, max(1, sum(client.nthreads().values())), per_task)
            yield from _in_input_order(_completed(client, function, items, args, tasks, on_error, bar))


def _result_or_error(result: Callable[[], Any], item: Any, on_error: Callable[[Any, BaseException], Any] | None) -> Any:
    """``result()``, or what ``on_error`` makes of its exception (without ``on_error``: raised)."""
    try:
        return result()
    except Exception as err:  # the function's own exception, or (on a cluster) KilledWorker
        if on_error is None:
            raise
        return on_error(item, err)


# a cluster task takes this share of the items left per worker (see task_items)
TASK_SHARE = 0.5


def task_items(order: Sequence[int], workers: int, most: int) -> list[list[int]]:
    """``order`` (item indices, the first to run first) cut into the items of each Dask task, ``most`` at most.

    Guided self-scheduling: each task takes :data:`TASK_SHARE` of the items left per worker (at least one), so the
    last tasks hold one item each, which the workers free at the end share out. A task costs ~12 ms of CPU
    besides its work (this process's scheduler and client ~6 ms, the worker ~5 ms: measured on 400 empty tasks,
    load 9), 4 % of a 0.3 s bag; ``most`` bounds the time between two results (the progress bar).
    """
    tasks: list[list[int]] = []
    start = 0
    while start < len(order):
        size = max(1, min(most, math.ceil(TASK_SHARE * (len(order) - start) / workers)))
        tasks.append(list(order[start : start + size]))
        start += size
    return tasks


def run_items(function: Callable[..., Any], items: Sequence[Any], *args: Any) -> list[tuple[bool, Any]]:
    """``function(item, *args)`` for each of ``items`` (one Dask task): ``(True, result)``, or ``(False,
    exception)`` when it raised, so that one item's failure leaves the others' results."""
    outcomes: list[tuple[bool, Any]] = []
    for item in items:
        try:
            outcomes.append((True, function(item, *args)))
        except Exception as err:
            outcomes.append((False, err))
    return outcomes


def _outcome(ok: bool, value: Any) -> Any:
    if not ok:
        raise value
    return value


def _completed(client: Any, function: Callable[..., Any], items: Sequence[Any], args: tuple,
               tasks: Sequence[Sequence[int]], on_error: Callable[[Any, BaseException], Any] | None,
               bar: Any) -> Iterator[tuple[int, Any]]:
    """``(k, result of items[k])`` as the cluster completes them; ``tasks``: the indices of each task's items,
    submitted in that order (the first runs first)."""
    # imported here: before, this process's Dask import (~0.6 s) delayed the forkserver's start
    from dask.distributed import as_completed

    futures = {client.submit(run_items, function, [items[k] for k in task], *args, pure=False,
                             priority=len(tasks) - rank): task for rank, task in enumerate(tasks)}
    try:
        for future in as_completed(futures):
            task = futures[future]
            try:
                outcomes = future.result()
            except Exception as err:  # the task's worker was lost (KilledWorker), or its results not sent
                outcomes = [(False, err)] * len(task)
            future.release()
            for k, (ok, value) in zip(task, outcomes):
                result = _result_or_error(lambda ok=ok, value=value: _outcome(ok, value), items[k], on_error)
                bar.update(1)
                yield k, result
    finally:
        client.cancel([f for f in futures if not f.done()])


def _in_input_order(completed: Iterator[tuple[int, Any]]) -> Iterator[Any]:
    """The results of ``(k, result)`` pairs that come in any order, yielded in the order of ``k`` (0, 1, …)."""
    waiting: dict[int, Any] = {}
    next_out = 0
    for k, result in completed:
        waiting[k] = result
        while next_out in waiting:
            yield waiting.pop(next_out)
            next_out += 1
