"""``bench speed`` times its quantities in turn within each repeat, so that a change of the machine's speed during
the run (a virtual CPU can run ~1.8x slower for tens of seconds) reaches all of them alike."""

from __future__ import annotations

import time

import numpy as np

from task_recognition.bench.speed import _timed


def test_each_repeat_calls_every_function_once_in_turn_and_times_each_call() -> None:
    """Three functions, four repeats: the calls interleave a, b, c, a, b, c, ...; each call's wall time is its own
    (b sleeps 20 ms, the others nothing) and its CPU time excludes the sleep."""
    calls: list[str] = []
    functions = {"a": lambda: calls.append("a"), "b": lambda: (calls.append("b"), time.sleep(0.02)),
                 "c": lambda: calls.append("c")}
    times = _timed(functions, 4)
    assert calls == ["a", "b", "c"] * 4
    assert set(times) == {"a", "b", "c"} and all(t.shape == (4, 2) for t in times.values())
    assert np.all(times["b"][:, 0] >= 19.0) and np.all(times["a"][:, 0] < 19.0) and np.all(times["c"][:, 0] < 19.0)
    assert np.all(times["b"][:, 1] < 10.0)
