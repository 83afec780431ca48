"""A scenario seen through the whole motion-capture chain: simulated mocap (:mod:`sot_sim.mocap`), the
calibration of eq. (12) on a static recording, and the IK of eq. (10)–(11) frame by frame."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from task_recognition.calibration import CalibrationResult, calibrate
from task_recognition.config import config_file
from task_recognition.mocap_ik import IKOptions, MocapIK, load_ik_options
from task_recognition.mocap_tracking import IKTrajectory, solve_recording
from task_recognition.robot import RobotModel, load_robot
from task_recognition.trajectory import JointTrajectory

from .mocap import MocapRecording, calibration_recording, simulator_from_setup
from .mocap_setup import MocapNoise, MocapSetup, load_mocap_setup

if TYPE_CHECKING:
    from .scenarios import ScenarioRun


@dataclass
class MocapChainResult:
    """A scenario seen through simulated mocap, calibrated and solved by the IK.

    Attributes:
        trajectory: the IK output (actuated joints + base pose), failed frames left out.
        recording: the simulated mocap of the motion.
        calibration: the calibration estimated from the static recording.
        ik: per-frame IK results (:class:`task_recognition.mocap_tracking.IKTrajectory`).
    """

    trajectory: JointTrajectory
    recording: MocapRecording
    calibration: CalibrationResult
    ik: IKTrajectory


def mocap_chain_full(
    times_s: np.ndarray,
    configurations: np.ndarray,
    robot: RobotModel,
    setup: MocapSetup,
    noise: MocapNoise | None = None,
    seed: int = 0,
    options: IKOptions | None = None,
    calibration_s: float = 1.0,
    source: str = "mocap",
) -> MocapChainResult:
    """Simulate mocap of a motion (T,), (T, nq), calibrate eq. (12) on a static recording at the reference
    configuration (half-sitting), and solve eq. (10)–(11) frame by frame."""
    simulator = simulator_from_setup(robot, setup, noise, seed)
    static = calibration_recording(simulator, robot.q_reference, calibration_s, setup.rate_hz)
    calibration = calibrate(robot, robot.q_reference, setup.bodies, static.poses, where=f"{source} calibration")
    recording = simulator.record(times_s, configurations)
    ik = MocapIK(robot, setup.bodies, options)
    solved = solve_recording(ik, calibration.calibration, recording.times_s, recording.poses, robot.q_reference, source)
    return MocapChainResult(solved.trajectory, recording, calibration, solved)


def mocap_chain(run: "ScenarioRun", noise: MocapNoise | None = None, seed: int = 0, robot: RobotModel | None = None) -> JointTrajectory:
    """The joint trajectory a mocap + IK pipeline observes for scenario ``run`` (eq. 10–12).

    ``noise`` defaults to ``config/mocap.yaml``'s (use :meth:`MocapNoise.noiseless` for none); the IK options
    are ``config/mocap_ik.yaml``'s. ``robot`` defaults to a model loaded from ``config/robot.yaml``.
    """
    robot = robot if robot is not None else load_robot(config_file("robot.yaml"))
    setup = load_mocap_setup(config_file("mocap.yaml"), robot)
    options = load_ik_options(config_file("mocap_ik.yaml"))
    result = mocap_chain_full(
        run.result.times_s, run.result.configurations, robot, setup, noise, seed, options, source=f"mocap of scenario {run.scenario.id}"
    )
    return result.trajectory
