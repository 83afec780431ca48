"""The Dask engine of the many-motion commands: results in input order, per-item errors, in-process fallback."""

from __future__ import annotations

import math

import pytest

from task_recognition.errors import ConfigError
from task_recognition.parallel import run_all


def _error_row(item, err):
    return ("error", item, type(err).__name__)


@pytest.mark.parametrize("jobs", [1, 2])
def test_results_come_in_input_order_and_errors_stay_per_item(jobs):
    """jobs=2 is a real LocalCluster of two worker processes; jobs=1 runs in this process."""
    items = [16.0, 1.0, -1.0, 9.0, 4.0]
    out = list(run_all(math.sqrt, items, jobs=jobs, desc="test", on_error=_error_row))
    assert out == [4.0, 1.0, ("error", -1.0, "ValueError"), 3.0, 2.0]


def test_without_on_error_the_exception_propagates():
    with pytest.raises(ValueError):
        list(run_all(math.sqrt, [1.0, -1.0], jobs=1))


def test_bad_job_count_and_unreachable_scheduler_are_one_line_errors(monkeypatch):
    monkeypatch.setattr("task_recognition.parallel.CONNECT_TIMEOUT_S", 2.0)
    with pytest.raises(ConfigError, match="--jobs must be >= 1"):
        list(run_all(math.sqrt, [1.0], jobs=0))
    with pytest.raises(ConfigError, match="cannot connect to the Dask scheduler tcp://127.0.0.1:9"):
        list(run_all(math.sqrt, [1.0], jobs=2, scheduler="tcp://127.0.0.1:9"))
