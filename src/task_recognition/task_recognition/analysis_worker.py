"""Reverse control in a process of its own, for the recognizer node: an analysis (hundreds of ms of Python and
pinocchio) then never holds the interpreter lock that the node's 1 kHz intake needs (a thread would: the stream
would back up in the middleware and lose samples).

The worker loads the pool once (:func:`load`, the process pool's initializer) and analyses trajectories sent to
it (:func:`analyze`); it ignores Ctrl-C, which the node handles (it shuts the worker down). No ROS here.
"""

from __future__ import annotations

import os
import signal
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path
from typing import Callable

from .pool import TaskPool, load_pool
from .results import RecognitionResult
from .reverse_control import RecognitionOptions, recognize
from .trajectory import decimated
from .trajectory import JointTrajectory

_POOL: TaskPool | None = None


ANALYSIS_NICENESS = 10  # added to the worker's nice value: the node's intake comes first when CPU is short


def load(pool_path: str) -> None:
    """Initializer of the worker process: lower its priority, load the pool; leave Ctrl-C to the parent.

    A separate process frees the intake from the interpreter lock, not from the CPU: when the machine is short
    of cores, an analysis at the node's priority takes half of what the node gets, and a 1 kHz stream then
    backs up in the middleware and loses samples. At nice +10 the analysis gets what the intake leaves.
    """
    global _POOL
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    os.nice(ANALYSIS_NICENESS)
    _POOL = load_pool(Path(pool_path))


def analyze(trajectory: JointTrajectory, options: RecognitionOptions,
            max_rate_hz: float = 0.0) -> tuple[RecognitionResult, float, int]:
    """(result, analysis time [s], k) of ``trajectory`` analysed on every k-th sample (:func:`decimated`)."""
    if _POOL is None:
        msg = "analysis worker used before load()"
        raise RuntimeError(msg)
    started = time.perf_counter()
    trajectory, step = decimated(trajectory, max_rate_hz)
    result = recognize(trajectory, _POOL, options)
    return result, time.perf_counter() - started, step


def start(pool_path: Path, on_ready: Callable[[int], None] | None = None) -> ProcessPoolExecutor:
    """One worker process (spawned: a fresh interpreter, nothing of the parent's threads) with the pool loaded;
    ``on_ready(pid)`` is called (from the executor's thread) once it has loaded it.

    The process is started now, not at the first analysis (the executor starts it at its first task): its
    imports and pool loading (seconds on a busy machine) would otherwise delay the first motion's result and
    queue the motions behind it.
    """
    executor = ProcessPoolExecutor(max_workers=1, mp_context=get_context("spawn"), initializer=load,
                                   initargs=(str(pool_path),))
    started = executor.submit(os.getpid)  # a no-op task: starts the process and its initializer
    if on_ready is not None:
        started.add_done_callback(lambda future: on_ready(future.result()) if not future.exception() else None)
    return executor
