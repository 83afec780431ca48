"""One engine for the many-motion commands (``batch``, ``bench accuracy``): Dask (``dask.distributed``).

:func:`run_all` applies a module-level function to every item and yields the results in input order, with a
progress bar. ``jobs=1`` without a scheduler runs in this process (no cluster to start); ``jobs=N`` starts a
:class:`~dask.distributed.LocalCluster` of N single-threaded worker processes on 127.0.0.1; ``scheduler=
"tcp://host:8786"`` uses an existing cluster (started by ``dask scheduler`` / ``dask worker``,
dask-jobqueue or dask-kubernetes): its workers need this package installed and the input files at the same
paths.
"""

from __future__ import annotations

import logging
import os
import warnings
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import Any

from .errors import ConfigError
from .progress import progress_bar

CONNECT_TIMEOUT_S = 10.0


def default_jobs() -> int:
    """Worker processes by default: the CPU cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


@contextmanager
def dask_client(jobs: int, scheduler: str | None = None) -> Iterator[Any]:
    """A Dask client on ``scheduler``, or on a local cluster of ``jobs`` worker processes (closed on exit)."""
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
    cluster = LocalCluster(n_workers=jobs, threads_per_worker=1, processes=True, host="127.0.0.1", scheduler_port=0,
                           dashboard_address=None, silence_logs=logging.ERROR)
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
) -> Iterator[Any]:
    """``function(item, *args)`` for every item, yielded in the order of ``items`` as soon as possible.

    ``function`` must be importable by the workers (a module-level function of an installed package). An
    exception it raises (or the loss of its worker) is passed to ``on_error(item, exception)``, whose return
    value takes the result's place; without ``on_error`` it propagates.
    """
    if jobs < 1:
        msg = f"--jobs must be >= 1, got {jobs}"
        raise ConfigError(msg)
    if not items:
        return
    with progress_bar(len(items), desc, unit) as bar:
        if jobs == 1 and not scheduler:
            for item in items:
                try:
                    result = function(item, *args)
                except Exception as err:
                    if on_error is None:
                        raise
                    result = on_error(item, err)
                bar.update(1)
                yield result
            return
        from dask.distributed import as_completed

        with dask_client(min(jobs, len(items)), scheduler) as client:
            futures = client.map(function, items, *[[a] * len(items) for a in args], pure=False)
            index = {future.key: k for k, future in enumerate(futures)}
            done: dict[int, Any] = {}
            next_out = 0
            try:
                for future in as_completed(futures):
                    k = index[future.key]
                    try:
                        done[k] = future.result()
                    except Exception as err:  # the function's own exception, or KilledWorker
                        if on_error is None:
                            raise
                        done[k] = on_error(items[k], err)
                    future.release()
                    bar.update(1)
                    while next_out in done:
                        yield done.pop(next_out)
                        next_out += 1
            finally:
                client.cancel([f for f in futures if not f.done()])
