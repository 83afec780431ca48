"""Reverse control in processes of their own, for the recognizer node: an analysis (hundreds of ms of Python and
pinocchio) then never holds the interpreter lock that the node's 1 kHz intake needs (a thread would: the stream
would back up in the middleware and lose samples).

Each worker loads the pool once (:func:`load`, the process pool's initializer) and analyses trajectories sent to
it (:func:`analyze`); it ignores Ctrl-C, which the node handles (it shuts the workers down).
:class:`AnalysisProcesses` runs several workers and gives each analysis to an idle one: a motion the pool does
not explain takes seconds (the separation search of :mod:`.reverse_control.separation`: ~1.2 s CPU for a
min-jerk return to half-sitting against ~0.1 s for a paper motion), and with one worker the next motion's
analysis waited behind it. No ROS here.
"""

from __future__ import annotations

import os
import signal
import threading
import time
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path
from typing import Callable

from .pool import TaskPool, load_pool
from .results import RecognitionResult
from .reverse_control import RecognitionOptions, recognize
from .trajectory import JointTrajectory, decimated, same_trajectory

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
    """(result, analysis time [s], k) of ``trajectory`` analysed on every k-th sample (:func:`decimated`).

    The result comes back without its ``first_iteration_fits``: the per-sample fits (for plots, ~99% of a pickled
    result: 170 kB for 600 samples) are on none of the node's outputs, and a pickle beyond the pipe's 64 kB
    makes the worker's write wait on the parent's reader thread, chunk by chunk.
    """
    if _POOL is None:
        msg = "analysis worker used before load()"
        raise RuntimeError(msg)
    started = time.perf_counter()
    trajectory, step = decimated(trajectory, max_rate_hz)
    result = recognize(trajectory, _POOL, options)
    elapsed = time.perf_counter() - started
    result.first_iteration_fits = []
    return result, elapsed, step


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


@dataclass
class _Job:
    """An analysis given to worker ``slot`` (then run by ``executor``), and what it analyses."""

    trajectory: JointTrajectory
    options: RecognitionOptions
    max_rate_hz: float
    slot: int
    executor: ProcessPoolExecutor
    future: Future

    def analyses(self, trajectory: JointTrajectory, options: RecognitionOptions, max_rate_hz: float) -> bool:
        return options == self.options and max_rate_hz == self.max_rate_hz and \
            same_trajectory(trajectory, self.trajectory)


class AnalysisProcesses:
    """``count`` worker processes (:func:`start`); :meth:`run` gives an analysis to the least busy one.

    :meth:`run` blocks its caller (a thread of the caller's own: one per analysis that may run at once); with
    ``count`` threads calling it, ``count`` analyses run side by side, so a long one (an unexplained motion)
    does not hold back the next. Results may then come out of order; each carries its motion. A worker that
    died is replaced by a new one (its analysis fails with :class:`BrokenProcessPool`, the others go on).
    ``on_ready(pids)`` is called once, when every worker has loaded the pool. :meth:`foresee` starts an analysis
    before it is asked for (a motion foreseen by the stream, :mod:`~task_recognition.stream_foresight`).
    """

    def __init__(self, pool_path: Path, count: int = 1, on_ready: Callable[[list[int]], None] | None = None) -> None:
        if count < 1:
            msg = f"analysis processes: count must be >= 1, got {count}"
            raise ValueError(msg)
        self.pool_path = pool_path
        self._lock = threading.Lock()
        self._ready: list[int] = []
        self._on_ready = on_ready
        self._executors = [start(pool_path, self._one_ready) for _ in range(count)]
        self._running = [0] * count
        self._foreseen: _Job | None = None

    @property
    def count(self) -> int:
        return len(self._executors)

    def _one_ready(self, pid: int) -> None:
        with self._lock:
            self._ready.append(pid)
            done = len(self._ready) == len(self._executors)
        if done and self._on_ready is not None:
            self._on_ready(sorted(self._ready))

    def _submit(self, trajectory: JointTrajectory, options: RecognitionOptions, max_rate_hz: float) -> _Job:
        """:func:`analyze` given to the worker with the fewest analyses running (the first of them on a tie)."""
        with self._lock:
            k = min(range(len(self._executors)), key=self._running.__getitem__)
            self._running[k] += 1
            executor = self._executors[k]
        try:
            future = executor.submit(analyze, trajectory, options, max_rate_hz)
        except BrokenProcessPool as err:  # the worker died since its last analysis
            future = Future()
            future.set_exception(err)
        future.add_done_callback(lambda _: self._finished(k))
        return _Job(trajectory, options, max_rate_hz, k, executor, future)

    def _finished(self, k: int) -> None:
        with self._lock:
            self._running[k] -= 1

    def foresee(self, trajectory: JointTrajectory, options: RecognitionOptions, max_rate_hz: float = 0.0) -> Future:
        """Start analysing ``trajectory`` now (its future): the next :meth:`run` takes this analysis's result if
        it is asked for the same (equal trajectory, bit for bit, and options), and cancels it otherwise."""
        job = self._submit(trajectory, options, max_rate_hz)
        with self._lock:
            previous, self._foreseen = self._foreseen, job
        if previous is not None:
            previous.future.cancel()
        return job.future

    def run(self, trajectory: JointTrajectory, options: RecognitionOptions,
            max_rate_hz: float = 0.0) -> tuple[RecognitionResult, float, int]:
        """:func:`analyze` in the worker with the fewest analyses running, or the foreseen analysis of the same."""
        with self._lock:
            job, self._foreseen = self._foreseen, None
        if job is not None and not job.analyses(trajectory, options, max_rate_hz):
            job.future.cancel()  # the motion did not come as foreseen (a late sample) or the options changed
            job = None
        job = job or self._submit(trajectory, options, max_rate_hz)
        try:
            return job.future.result()
        except BrokenProcessPool:
            with self._lock:
                if self._executors[job.slot] is job.executor:  # not yet replaced by another caller
                    self._executors[job.slot] = start(self.pool_path)
            raise

    def shutdown(self) -> None:
        if self._foreseen is not None:
            self._foreseen.future.cancel()
        for executor in self._executors:
            executor.shutdown(wait=False, cancel_futures=True)
