"""Simulated motion capture: what a 10-camera system reports while the robot moves.

For every frame and tracked body i the simulator outputs ``^{W_C}R̂_{M_i}`` — the inverse of eq. (12)
(:mod:`task_recognition.calibration`) applied to the model placement, plus measurement noise::

    ^{W_C}R̂_{M_i}(t) = (^W R_{W_C})⁻¹ · ^W R_{q_i}(q(t)) · (^{M_i}R_{q_i})⁻¹ · N_i(t)

with the unknown frames ``^W R_{W_C}`` and ``^{M_i}R_{q_i}`` of ``config/mocap.yaml`` (``simulated_frames``),
``N_i = (exp3(δθ), δp)``: δp ~ N(0, σ_p² I) [m] in the mocap frame, δθ ~ N(0, σ_o² I) [rad] in the body frame.
A body is occluded in a frame with probability ``occlusion_probability`` (its pose is NaN). Optionally the
start-up ankle flexibility the paper skips (Sec. VI-A, first 100 ms) is added: the whole robot rocks about the
pivot frame's y axis by ``A · e^{−t/τ} · sin(2π f t)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from task_recognition.calibration import CalibrationResult, MocapCalibration, calibrate
from task_recognition.config import load_yaml, require, typed_fields
from task_recognition.errors import ConfigError
from task_recognition.mocap_ik import IKOptions, MocapIK, check_bodies
from task_recognition.mocap_tracking import IKTrajectory, solve_recording
from task_recognition.robot import RobotModel
from task_recognition.trajectory import JointTrajectory

if TYPE_CHECKING:
    from task_recognition.bag import BagWriter

    from .scenarios import ScenarioRun


@dataclass
class MocapNoise:
    """Measurement model of the simulated mocap.

    Attributes:
        position_std_m: σ_p per axis of each body position [m].
        orientation_std_deg: σ_o per axis of each body orientation [deg].
        occlusion_probability: probability that a body is missing from a frame.
        flexibility_amplitude_deg: amplitude of the start-up flexibility rocking (0: off) [deg].
        flexibility_frequency_hz: its frequency [Hz].
        flexibility_decay_s: its decay time τ [s].
        flexibility_pivot: frame the robot rocks about (the ankle flexibility: the support sole).
    """

    position_std_m: float = 0.0005  # the defaults of config/mocap.yaml
    orientation_std_deg: float = 0.25
    occlusion_probability: float = 0.01
    flexibility_amplitude_deg: float = 0.0
    flexibility_frequency_hz: float = 8.0
    flexibility_decay_s: float = 0.04
    flexibility_pivot: str = "left_sole_link"

    def validate(self, where: str) -> None:
        for key in ("position_std_m", "orientation_std_deg", "flexibility_amplitude_deg"):
            if not getattr(self, key) >= 0.0:
                msg = f"{where}: {key} must be >= 0, got {getattr(self, key)}"
                raise ConfigError(msg)
        if not 0.0 <= self.occlusion_probability < 1.0:
            msg = f"{where}: occlusion_probability must be in [0, 1), got {self.occlusion_probability}"
            raise ConfigError(msg)
        if not (self.flexibility_frequency_hz > 0.0 and self.flexibility_decay_s > 0.0):
            msg = f"{where}: flexibility_frequency_hz and flexibility_decay_s must be > 0"
            raise ConfigError(msg)

    @staticmethod
    def noiseless() -> "MocapNoise":
        return MocapNoise(0.0, 0.0, 0.0)

    @staticmethod
    def from_dict(doc: dict[str, Any], where: str) -> "MocapNoise":
        values = typed_fields(MocapNoise, doc, where)
        noise = MocapNoise(**values)
        noise.validate(where)
        return noise


@dataclass
class MocapSetup:
    """Contents of ``config/mocap.yaml``: tracked bodies, default noise, rate and the simulated unknown frames."""

    bodies: list[str]
    noise: MocapNoise
    rate_hz: float
    true_frames: MocapCalibration  # the simulated ^W R_{W_C} and ^{M_i}R_{q_i} that calibration must recover
    source: str = "mocap.yaml"


def load_mocap_setup(path: str | Path, robot: RobotModel | None = None) -> MocapSetup:
    """Load and validate ``config/mocap.yaml``."""
    path = Path(path)
    doc = load_yaml(path)
    where = str(path)
    bodies = check_bodies(require(doc, "bodies", where), robot, f"{where} bodies")
    noise_doc = doc.get("noise", {}) or {}
    if not isinstance(noise_doc, dict):
        msg = f"{where}: noise must be a mapping"
        raise ConfigError(msg)
    noise = MocapNoise.from_dict(noise_doc, f"{where} noise")
    try:
        rate_hz = float(doc.get("rate_hz", 200.0))
    except (TypeError, ValueError) as err:
        msg = f"{where}: rate_hz must be a number"
        raise ConfigError(msg) from err
    if not rate_hz > 0.0:
        msg = f"{where}: rate_hz must be > 0"
        raise ConfigError(msg)
    frames = MocapCalibration.from_dict(require(doc, "simulated_frames", where), f"{where} simulated_frames")
    missing = [b for b in bodies if b not in frames.body_offsets]
    if missing:
        msg = f"{where}: simulated_frames.body_offsets has no entry for body {missing[0]!r}"
        raise ConfigError(msg)
    return MocapSetup(bodies, noise, rate_hz, frames, where)


def random_unknown_frames(bodies: list[str], seed: int) -> MocapCalibration:
    """Unknown frames for a simulated mocap: the mocap world a few metres away and turned about the vertical
    (slightly tilted), each virtual body's axes turned arbitrarily about an origin at its link origin (the
    calibration's gauge assumption). Used once to write ``config/mocap.yaml``."""
    rng = np.random.default_rng(seed)
    yaw = rng.uniform(-np.pi, np.pi)
    tilt = rng.normal(0.0, np.radians(1.0), 2)
    world = pin.SE3(pin.rpy.rpyToMatrix(tilt[0], tilt[1], yaw), rng.uniform(-3.0, 3.0, 3) * np.array([1.0, 1.0, 0.1]))
    offsets = {name: pin.SE3(pin.exp3(rng.normal(0.0, 1.0, 3)), np.zeros(3)) for name in bodies}
    return MocapCalibration(world, offsets)


@dataclass
class MocapRecording:
    """Simulated mocap frames.

    Attributes:
        times_s: frame stamps (T,) [s].
        bodies: tracked body names (order of ``poses``' second axis).
        poses: ``^{W_C}R̂_{M_i}`` (T, B, 7) ``[x, y, z, qx, qy, qz, qw]``; NaN rows for occluded bodies.
    """

    times_s: np.ndarray
    bodies: list[str]
    poses: np.ndarray
    occluded: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), dtype=bool))  # (T, B)


class MocapSimulator:
    """Turns robot configurations into mocap frames (see module docstring)."""

    def __init__(
        self, robot: RobotModel, bodies: list[str], true_frames: MocapCalibration, noise: MocapNoise, seed: int = 0
    ) -> None:
        self.robot = robot
        self.bodies = check_bodies(bodies, robot, "mocap bodies")
        noise.validate("mocap noise")
        self.noise = noise
        self.frame_ids = [robot.frame_id(name) for name in self.bodies]
        missing = [b for b in self.bodies if b not in true_frames.body_offsets]
        if missing:
            msg = f"simulated mocap frames have no offset for body {missing[0]!r}"
            raise ConfigError(msg)
        self.mocap_from_world = true_frames.world_from_mocap.inverse()
        self.inverse_offsets = [true_frames.body_offsets[b].inverse() for b in self.bodies]
        self.pivot_id = robot.frame_id(noise.flexibility_pivot)
        self.rng = np.random.default_rng(seed)
        self.data = robot.model.createData()
        self._pivot: pin.SE3 | None = None

    def reset(self) -> None:
        """Start a new motion: the flexibility pivot is taken again from the next frame."""
        self._pivot = None

    def flexibility(self, t_s: float) -> pin.SE3:
        """World-frame rocking displacement at time ``t_s`` after the start (identity when off)."""
        amp = np.radians(self.noise.flexibility_amplitude_deg)
        if amp == 0.0 or self._pivot is None:
            return pin.SE3.Identity()
        angle = amp * np.exp(-t_s / self.noise.flexibility_decay_s) * np.sin(2.0 * np.pi * self.noise.flexibility_frequency_hz * t_s)
        rock = pin.SE3(pin.exp3(angle * self._pivot.rotation[:, 1]), np.zeros(3))
        return pin.SE3(np.eye(3), self._pivot.translation) * rock * pin.SE3(np.eye(3), -self._pivot.translation)

    def frame(self, q: np.ndarray, t_s: float = 0.0) -> np.ndarray:
        """One mocap frame (B, 7) of configuration ``q`` at ``t_s`` seconds after the start of the motion."""
        pin.framesForwardKinematics(self.robot.model, self.data, np.asarray(q, dtype=float))
        if self._pivot is None:
            self._pivot = pin.SE3(self.data.oMf[self.pivot_id])
        rock = self.flexibility(t_s)
        out = np.empty((len(self.bodies), 7))
        sigma_p, sigma_o = self.noise.position_std_m, np.radians(self.noise.orientation_std_deg)
        for b, fid in enumerate(self.frame_ids):
            pose = self.mocap_from_world * rock * self.data.oMf[fid] * self.inverse_offsets[b]
            if sigma_o > 0.0:
                pose = pose * pin.SE3(pin.exp3(self.rng.normal(0.0, sigma_o, 3)), np.zeros(3))
            xyzquat = pin.SE3ToXYZQUAT(pose)
            if sigma_p > 0.0:
                xyzquat[:3] += self.rng.normal(0.0, sigma_p, 3)
            out[b] = xyzquat
        if self.noise.occlusion_probability > 0.0:
            out[self.rng.random(len(self.bodies)) < self.noise.occlusion_probability] = np.nan
        return out

    def record(self, times_s: np.ndarray, configurations: np.ndarray) -> MocapRecording:
        """Mocap frames of a sampled motion (T,), (T, nq)."""
        times_s = np.asarray(times_s, dtype=float)
        self.reset()
        t0 = float(times_s[0]) if times_s.size else 0.0
        poses = np.array([self.frame(q, float(t) - t0) for t, q in zip(times_s, configurations)])
        return MocapRecording(times_s, list(self.bodies), poses, ~np.all(np.isfinite(poses), axis=2))


def simulator_from_setup(robot: RobotModel, setup: MocapSetup, noise: MocapNoise | None = None, seed: int = 0) -> MocapSimulator:
    """A simulator of ``setup``'s bodies and unknown frames with ``noise`` (default: the setup's)."""
    return MocapSimulator(robot, setup.bodies, setup.true_frames, noise if noise is not None else replace(setup.noise), seed)


def calibration_recording(simulator: MocapSimulator, q_ref: np.ndarray, duration_s: float, rate_hz: float) -> MocapRecording:
    """Mocap frames of the robot standing still at ``q_ref`` (the input of :func:`task_recognition.calibration.calibrate`)."""
    steps = max(1, int(round(duration_s * rate_hz)))
    q = np.tile(np.asarray(q_ref, dtype=float), (steps, 1))
    return simulator.record(np.arange(steps) / rate_hz, q)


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
    from task_recognition.mocap_ik import load_ik_options
    from task_recognition.robot import load_robot

    from task_recognition.config import config_file

    robot = robot if robot is not None else load_robot(config_file("robot.yaml"))
    setup = load_mocap_setup(config_file("mocap.yaml"), robot)
    options = load_ik_options(config_file("mocap_ik.yaml"))
    result = mocap_chain_full(
        run.result.times_s, run.result.configurations, robot, setup, noise, seed, options, source=f"mocap of scenario {run.scenario.id}"
    )
    return result.trajectory


# ------------------------------------------------------------------------------------------- bags

MOCAP_TOPIC = "/mocap/bodies"
POSE_ARRAY_TYPE = "geometry_msgs/msg/PoseArray"
MOCAP_FRAME = "mocap"
TRUTH_JOINT_STATES_TOPIC = "/ground_truth/joint_states"
TRUTH_BASE_POSE_TOPIC = "/ground_truth/base_pose"
REPO_MOCAP_BAGS = Path(__file__).resolve().parents[3] / "bags" / "paper_mocap"
CALIBRATION_BAG = "calibration"


def write_mocap(bag: "BagWriter", times_s: np.ndarray, poses: np.ndarray, t0_ns: int, topic: str = MOCAP_TOPIC) -> None:
    """Every mocap frame (T, B, 7) as a ``geometry_msgs/PoseArray`` on ``topic``, stamped ``t0_ns + times_s``."""
    from task_recognition.bag import stamps_ns, typestore

    types = typestore().types
    for t_ns, frame in zip(stamps_ns(times_s, t0_ns), poses):
        header = types["std_msgs/msg/Header"](
            stamp=types["builtin_interfaces/msg/Time"](sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000),
            frame_id=MOCAP_FRAME,
        )
        msg_poses = [
            types["geometry_msgs/msg/Pose"](
                position=types["geometry_msgs/msg/Point"](x=float(r[0]), y=float(r[1]), z=float(r[2])),
                orientation=types["geometry_msgs/msg/Quaternion"](x=float(r[3]), y=float(r[4]), z=float(r[5]), w=float(r[6])),
            )
            for r in frame
        ]
        bag.write(topic, POSE_ARRAY_TYPE, t_ns, types[POSE_ARRAY_TYPE](header=header, poses=msg_poses))


def record_calibration_bag(path: Path, robot: RobotModel, setup: MocapSetup, seed: int, duration_s: float = 2.0,
                           storage: str = "mcap") -> int:
    """A bag of the robot standing at its reference configuration seen by the simulated mocap (the input of
    ``task-recognition calibrate``); returns the number of frames."""
    from task_recognition.bag import BagWriter

    from .record_all import T0_NS

    static = calibration_recording(simulator_from_setup(robot, setup, seed=seed), robot.q_reference, duration_s, setup.rate_hz)
    with BagWriter(path, storage=storage, overwrite=True) as bag:
        write_mocap(bag, static.times_s, static.poses, T0_NS)
    return static.times_s.size


def record_mocap_run(path: Path, run: "ScenarioRun", robot: RobotModel, setup: MocapSetup, calibration: MocapCalibration,
                     options: IKOptions, seed: int, storage: str = "mcap") -> IKTrajectory:
    """One motion seen through simulated mocap: ``/mocap/bodies``, the IK output on ``/joint_states`` +
    ``/base_pose``, the ground truth on ``/ground_truth`` (task set), ``/ground_truth/joint_states`` and
    ``/ground_truth/base_pose``. Failed IK frames are absent from ``/joint_states``."""
    from task_recognition.bag import BagWriter, stamps_ns

    from .record_all import T0_NS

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
    from task_recognition.calibration import save_calibration
    from task_recognition.mocap_ik import load_ik_options
    from task_recognition.progress import progress_bar

    from task_recognition.config import config_file

    from .scenarios import load_scenarios, simulate_scenario

    scenarios = load_scenarios(config_file("scenarios.yaml"))
    ids = list(scenario_ids) if scenario_ids else scenarios.ids
    selected = [scenarios[sid] for sid in ids]
    pool = scenarios.load_pool()
    robot = pool.robot
    setup = load_mocap_setup(config_file("mocap.yaml"), robot)
    options = load_ik_options(config_file("mocap_ik.yaml"))
    cal_path = Path(out) / CALIBRATION_BAG
    frames = record_calibration_bag(cal_path, robot, setup, seed, storage=storage)
    from task_recognition.calibration_cli import read_mocap_bag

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
    """``python -m sot_sim.mocap [ID ...] [--out DIR]``: write the paper motions seen through simulated mocap."""
    import argparse
    import sys

    from task_recognition.errors import TaskRecognitionError

    parser = argparse.ArgumentParser(prog="python -m sot_sim.mocap", description=main.__doc__)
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
