"""The Dask engine of the many-motion commands: results in input order, per-item errors, in-process fallback."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest

from task_recognition.errors import ConfigError
from task_recognition import parallel
from task_recognition.parallel import run_all


def _error_row(item, err):
    return ("error", item, type(err).__name__)


# on 2 workers, up to 4 items a task, the first task holds the first three (task_items): a failing item among others
ITEMS = [16.0, -1.0, 1.0, 9.0, 4.0, 25.0, 36.0, -4.0, 49.0, 64.0, 81.0, 100.0]
EXPECTED = [4.0, ["error", -1.0, "ValueError"], 1.0, 3.0, 2.0, 5.0, 6.0, ["error", -4.0, "ValueError"], 7.0, 8.0, 9.0,
            10.0]


def test_results_come_in_input_order_and_errors_stay_per_item_in_process():
    assert [list(r) if isinstance(r, tuple) else r for r in run_all(math.sqrt, ITEMS, jobs=1, on_error=_error_row)] == EXPECTED


def test_results_come_in_input_order_and_errors_stay_per_item_on_a_local_cluster():
    """A real LocalCluster of two worker processes (in a child process: its Dask client and multiprocessing
    helpers must not outlive the test)."""
    script = (
        "import json, math\n"
        "from task_recognition.parallel import run_all\n"
        f"out = list(run_all(math.sqrt, {ITEMS!r}, jobs=2, per_task=4, on_error=lambda i, e: ('error', i, type(e).__name__)))\n"
        "print(json.dumps(out))\n"
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout.splitlines()[-1]) == EXPECTED


def test_without_on_error_the_exception_propagates():
    with pytest.raises(ValueError):
        list(run_all(math.sqrt, [1.0, -1.0], jobs=1))


def test_bad_job_count_and_unreachable_scheduler_are_one_line_errors(monkeypatch):
    monkeypatch.setattr("task_recognition.parallel.CONNECT_TIMEOUT_S", 2.0)
    with pytest.raises(ConfigError, match="--jobs must be >= 1"):
        list(run_all(math.sqrt, [1.0], jobs=0))
    with pytest.raises(ConfigError, match="cannot connect to the Dask scheduler tcp://127.0.0.1:9"):
        list(run_all(math.sqrt, [1.0], jobs=1, scheduler="tcp://127.0.0.1:9"))


def test_prestart_starts_a_forkserver_only_for_a_local_cluster(monkeypatch):
    """``prestart`` starts what ``run_all`` would (a local cluster: ``jobs`` > 1, no scheduler) with the same
    modules, and nothing for an in-process run or an existing cluster."""
    started = []
    monkeypatch.setattr(parallel, "start_forkserver", started.append)
    parallel.prestart(math.sqrt, 1)
    parallel.prestart(math.sqrt, 2, "tcp://127.0.0.1:9")
    assert started == []
    parallel.prestart(_error_row, 2, None, ["json"])
    assert started == [parallel.worker_modules(_error_row, ["json"])] == [[__name__, "json"]]


def test_the_workers_modules_are_imported_with_the_collector_paused_then_frozen_and_it_is_on_for_the_tasks():
    """Local workers (forked from the forkserver) and the in-process run start their tasks with the collector on
    and the preloaded modules (Dask's, for the workers: ~10⁵ objects) in the frozen generation that its passes
    skip (:mod:`task_recognition.preload`); the forkserver itself imported them with the collector off."""
    script = (
        "import functools, gc, json, operator, os\n"
        "from task_recognition.parallel import run_all\n"
        "local = list(run_all(operator.call, [gc.isenabled, gc.get_freeze_count], jobs=1))\n"
        "gc.unfreeze()\n"
        "variable = functools.partial(os.getenv, 'TASK_RECOGNITION_PRELOAD')\n"
        "cluster = list(run_all(operator.call, [gc.isenabled, gc.get_freeze_count, variable], jobs=2))\n"
        "print(json.dumps([local, cluster]))\n"
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    (local_on, local_frozen), (worker_on, worker_frozen, worker_variable) = json.loads(done.stdout.splitlines()[-1])
    assert local_on and worker_on
    assert local_frozen > 0 and worker_frozen > 50_000
    assert worker_variable is None  # the list of modules to preload was the forkserver's alone


def test_a_cluster_task_holds_a_share_of_the_items_left_at_most_per_task_and_the_last_ones_hold_one():
    """Several items a Dask task (fewer round trips and less scheduler work), in run order, each item once; the
    tasks shrink so that the last ones, which the free workers share at the end, are single items."""
    tasks = parallel.task_items(list(range(40)), 2, 8)
    assert [len(t) for t in tasks] == [8, 8, 6, 5, 4, 3, 2, 1, 1, 1, 1]
    assert [k for t in tasks for k in t] == list(range(40))
    assert [len(t) for t in parallel.task_items(list(range(40)), 2, 100)] == [10, 8, 6, 4, 3, 3, 2, 1, 1, 1, 1]
    order = [5, 3, 0, 4, 1, 2]
    assert [k for t in parallel.task_items(order, 3, 8) for k in t] == order
    assert parallel.task_items(order, 12, 8) == parallel.task_items(order, 1, 1) == [[k] for k in order]
    assert parallel.task_items([], 2, 8) == []


def test_one_item_failing_in_a_task_of_several_leaves_the_others_results():
    """A task of several items (run_items, as a worker runs it): the failing item's exception, in its place."""
    outcomes = parallel.run_items(math.sqrt, [4.0, -1.0, 9.0])
    assert [ok for ok, _ in outcomes] == [True, False, True]
    assert outcomes[0][1] == 2.0 and outcomes[2][1] == 3.0 and isinstance(outcomes[1][1], ValueError)
