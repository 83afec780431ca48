"""The recognizer node in this process, its analysis processes replaced by a recorder: a foreseen motion is not
analysed early while ``max_pending_analyses`` motions already wait for the analysis (the backlog that refuses the
next motion), and is once they no longer wait."""

from __future__ import annotations

from concurrent.futures import Future

import numpy as np
import pytest


def test_no_analysis_is_foreseen_while_the_backlog_is_full(ros_env: dict, monkeypatch: pytest.MonkeyPatch) -> None:
    import rclpy

    from task_recognition.nodes import recognizer
    from task_recognition.stream import MotionForeseen
    from task_recognition.trajectory import JointTrajectory

    foreseen: list[JointTrajectory] = []

    class Recorder:  # stands for AnalysisProcesses: no process, records what would be analysed early
        def __init__(self, *args) -> None:
            pass

        def foresee(self, trajectory, options, max_rate_hz) -> None:
            foreseen.append(trajectory)

        def shutdown(self) -> None:
            pass

    for key in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "AMENT_PREFIX_PATH"):
        monkeypatch.setenv(key, ros_env[key])
    monkeypatch.setattr(recognizer.analysis_worker, "AnalysisProcesses", Recorder)
    motion = MotionForeseen(JointTrajectory(np.arange(3) * 0.005, ["a"], np.zeros((3, 1))))
    rclpy.init()
    try:
        node = recognizer.RecognizerNode()
        try:
            node._pending = [Future() for _ in range(node.values["max_pending_analyses"])]  # none done
            node._handle([motion])
            assert foreseen == []
            node._pending[0].set_result((True, ""))  # one of them is done: room for one more
            node._handle([motion])
            assert foreseen == [motion.trajectory]
        finally:
            node.close()
            node.destroy_node()
    finally:
        rclpy.try_shutdown()
