"""Bags of the simulated motion capture (``python -m sot_sim.record_all --mocap``): ``<out>/calibration`` (the
robot standing, for ``task-recognition calibrate``) and ``<out>/motion_<id>`` per scenario, with the mocap
frames, the IK output and the ground truth."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from task_recognition.bag_format import header, typestore
from task_recognition.bag_writer import BagWriter, stamps_ns
from task_recognition.calibration import MocapCalibration, calibrate, save_calibration
from task_recognition.calibration_cli import read_mocap_bag
from task_recognition.config import config_file
from task_recognition.errors import TaskRecognitionError
from task_recognition.mocap_ik import IKOptions, MocapIK, load_ik_options
from task_recognition.mocap_tracking import IKTrajectory, solve_recording
from task_recognition.progress import progress_bar
from task_recognition.robot import RobotModel

from .mocap import calibration_recording, simulator_from_setup
from .mocap_setup import MOCAP_FRAME, MocapSetup, load_mocap_setup
from .scenarios import ScenarioRun, load_scenarios, simulate_scenario
from .standing import T0_NS

MOCAP_TOPIC = "/mocap/bodies"
POSE_ARRAY_TYPE = "geometry_msgs/msg/PoseArray"
TRUTH_JOINT_STATES_TOPIC = "/ground_truth/joint_states"
TRUTH_BASE_POSE_TOPIC = "/ground_truth/base_pose"
REPO_MOCAP_BAGS = Path(__file__).resolve().parents[3] / "bags" / "paper_mocap"
CALIBRATION_BAG = "calibration"


def write_mocap(bag: BagWriter, times_s: np.ndarray, poses: np.ndarray, t0_ns: int, topic: str = MOCAP_TOPIC) -> None:
    """Every mocap frame (T, B, 7) as a ``geometry_msgs/PoseArray`` on ``topic``, stamped ``t0_ns + times_s``."""
    types = typestore().types
    for t_ns, frame in zip(stamps_ns(times_s, t0_ns), poses):
        msg_poses = [
            types["geometry_msgs/msg/Pose"](
                position=types["geometry_msgs/msg/Point"](x=float(r[0]), y=float(r[1]), z=float(r[2])),
                orientation=types["geometry_msgs/msg/Quaternion"](x=float(r[3]), y=float(r[4]), z=float(r[5]), w=float(r[6])),
            )
            for r in frame
        ]
        bag.write(topic, POSE_ARRAY_TYPE, t_ns, types[POSE_ARRAY_TYPE](header=header(t_ns, MOCAP_FRAME), poses=msg_poses))


def record_calibration_bag(path: Path, robot: RobotModel, setup: MocapSetup, seed: int, duration_s: float = 2.0,
                           storage: str = "mcap") -> int:
    """A bag of the robot standing at its reference configuration seen by the simulated mocap (the input of
    ``task-recognition calibrate``); returns the number of frames."""
    static = calibration_recording(simulator_from_setup(robot, setup, seed=seed), robot.q_reference, duration_s, setup.rate_hz)
    with BagWriter(path, storage=storage, overwrite=True) as bag:
        write_mocap(bag, static.times_s, static.poses, T0_NS)
    return static.times_s.size


def record_mocap_run(path: Path, run: ScenarioRun, robot: RobotModel, setup: MocapSetup, calibration: MocapCalibration,
                     options: IKOptions, seed: int, storage: str = "mcap") -> IKTrajectory:
    """One motion seen through simulated mocap: ``/mocap/bodies``, the IK output on ``/joint_states`` +
    ``/base_pose``, the ground truth on ``/ground_truth`` (task set), ``/ground_truth/joint_states`` and
    ``/ground_truth/base_pose``. Failed IK frames are absent from ``/joint_states``."""
    simulator = simulator_from_setup(robot, setup, seed=seed)
    recording = simulator.record(run.result.times_s, run.result.configurations)
    solved = solve_recording(MocapIK(robot, setup.bodies, options), calibration, recording.times_s, recording.poses,
                             robot.q_reference, f"mocap of scenario {run.scenario.id}")
    truth = run.trajectory(robot.actuated_joints)
    with BagWriter(path, storage=storage, overwrite=True) as bag:
        bag.write_ground_truth(T0_NS, run.ground_truth_dict())
        write_mocap(bag, recording.times_s, recording.poses, T0_NS)
        bag.write_trajectory(solved.trajectory, T0_NS)
        for k, t_ns in enumerate(stamps_ns(truth.times_s, T0_NS)):
            bag.write_joint_states(t_ns, truth.joint_names, truth.positions[k], run.joint_velocities()[k],
                                   topic=TRUTH_JOINT_STATES_TOPIC)
            bag.write_base_pose(t_ns, truth.base_poses[k], topic=TRUTH_BASE_POSE_TOPIC)
    return solved


def record_paper_mocap(out: Path, scenario_ids: list[str] | None = None, seed: int = 0, storage: str = "mcap",
                       calibration_out: Path | None = None) -> list[tuple[str, Path, int, int]]:
    """``<out>/calibration`` (static half-sitting, calibrated with :func:`calibrate`, written to
    ``calibration_out`` if given) and ``<out>/motion_<id>`` for each scenario. Returns (id, path, frames, failed)."""
    scenarios = load_scenarios(config_file("scenarios.yaml"))
    ids = list(scenario_ids) if scenario_ids else scenarios.ids
    selected = [scenarios[sid] for sid in ids]
    pool = scenarios.load_pool()
    robot = pool.robot
    setup = load_mocap_setup(config_file("mocap.yaml"), robot)
    options = load_ik_options(config_file("mocap_ik.yaml"))
    cal_path = Path(out) / CALIBRATION_BAG
    frames = record_calibration_bag(cal_path, robot, setup, seed, storage=storage)
    _, static = read_mocap_bag(cal_path, len(setup.bodies))
    result = calibrate(robot, robot.q_reference, setup.bodies, static, where=f"bag {cal_path}")
    if calibration_out is not None:
        save_calibration(result, calibration_out, source=str(cal_path))
    written = [(CALIBRATION_BAG, cal_path, frames, 0)]
    with progress_bar(len(selected), "recording mocap", "bag") as bar:
        for scenario in selected:
            run = simulate_scenario(scenario, pool, scenarios)
            path = Path(out) / f"motion_{scenario.id}"
            motion_seed = seed + 1 + scenarios.ids.index(scenario.id)  # the same bag whichever subset is recorded
            solved = record_mocap_run(path, run, robot, setup, result.calibration, options, motion_seed, storage)
            written.append((scenario.id, path, len(solved.frames), len(solved.failures)))
            bar.update(1)
    return written


def main(argv: list[str] | None = None) -> int:
    """``python -m sot_sim.mocap_bags [ID ...] [--out DIR]``: write the paper motions seen through simulated mocap."""
    parser = argparse.ArgumentParser(prog="python -m sot_sim.mocap_bags", description=main.__doc__)
    parser.add_argument("scenarios", nargs="*", metavar="ID", help="scenario ids (default: all)")
    parser.add_argument("--out", type=Path, default=REPO_MOCAP_BAGS, help=f"output directory (default {REPO_MOCAP_BAGS})")
    parser.add_argument("--seed", type=int, default=0, help="noise seed (default 0)")
    parser.add_argument("--calibration-out", type=Path, default=None,
                        help="also write the calibration estimated from <out>/calibration to this file")
    args = parser.parse_args(sys.argv[1:] if argv is None else argv)
    try:
        written = record_paper_mocap(args.out, args.scenarios, args.seed, calibration_out=args.calibration_out)
    except TaskRecognitionError as err:
        print(f"{parser.prog}: error: {err}", file=sys.stderr)
        return 1
    for sid, path, frames, failed in written:
        print(f"{path}: {sid}, {frames} frames, {failed} IK frames not solved")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
