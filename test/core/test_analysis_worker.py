"""The recognizer's analysis processes (no ROS): results equal ``recognize()`` in this process, with two
processes a long analysis (a motion the pool does not explain) does not hold back a short one, and an analysis
started early (a foreseen motion) is taken only for an equal trajectory."""

from __future__ import annotations

import copy
import time
from concurrent.futures import ThreadPoolExecutor

from latency_motions import motion_and_return
from task_recognition.analysis_worker import AnalysisProcesses
from task_recognition.pool import load_pool
from task_recognition.reverse_control import RecognitionOptions, recognize
from task_recognition.trajectory import JointTrajectory


def test_two_analysis_processes_give_recognize_results_and_a_long_analysis_does_not_hold_back_a_short_one(
        config_dir) -> None:
    """The return is submitted first, the paper motion 0.2 s later (as the next motion would be): its result
    comes before the return's, and both results equal ``recognize()`` here, field by field (floats bit for bit),
    but for the per-sample fits, which are not sent back (on none of the node's outputs)."""
    motion, ret = motion_and_return()
    options = RecognitionOptions()
    ready: list[list[int]] = []
    workers = AnalysisProcesses(config_dir / "task_pool.yaml", 2, ready.append)
    finished: dict[str, float] = {}

    def run(name: str, trajectory: JointTrajectory):
        result = workers.run(trajectory, options)
        finished[name] = time.monotonic()
        return result

    try:
        with ThreadPoolExecutor(max_workers=2) as threads:
            warm = [threads.submit(workers.run, motion, options) for _ in range(2)]  # one in each process
            [future.result() for future in warm]  # (the lazy imports of a process's first analysis)
            deadline = time.monotonic() + 120.0
            while not ready and time.monotonic() < deadline:
                time.sleep(0.05)
            assert ready and len(ready[0]) == 2, f"the two analysis processes did not get ready: {ready}"
            long = threads.submit(run, "return", ret)
            time.sleep(0.2)
            short = threads.submit(run, "motion", motion)
            (ret_result, _, ret_step), (result, _, step) = long.result(), short.result()
    finally:
        workers.shutdown()
    assert finished["motion"] < finished["return"], "the paper motion waited for the return's analysis"
    assert step == ret_step == 1
    pool = load_pool(config_dir / "task_pool.yaml")  # the workers' pool, loaded here
    assert result.to_dict() == recognize(motion, pool, options).to_dict()
    assert ret_result.to_dict() == recognize(ret, pool, options).to_dict()
    assert result.first_iteration_fits == [] and ret_result.first_iteration_fits == []


def test_a_foreseen_analysis_is_taken_for_an_equal_trajectory_and_never_for_another(config_dir) -> None:
    """foresee(motion), then run() of an equal copy returns that very analysis (the same result object, no second
    one); after foresee(motion), run() of the motion less its last sample analyses that one: its result equals
    ``recognize()`` of it here, not the foreseen motion's."""
    motion, _ = motion_and_return()
    shorter = motion.slice(0, motion.n_samples - 1)
    options = RecognitionOptions()
    workers = AnalysisProcesses(config_dir / "task_pool.yaml", 1)
    try:
        foreseen = workers.foresee(motion, options)
        assert workers.run(copy.deepcopy(motion), options) is foreseen.result()
        workers.foresee(motion, options)
        result, _, _ = workers.run(shorter, options)
    finally:
        workers.shutdown()
    pool = load_pool(config_dir / "task_pool.yaml")
    assert result.to_dict() == recognize(shorter, pool, options).to_dict()
    assert result.to_dict() != foreseen.result()[0].to_dict()
