"""``task-recognition bench ik``: accuracy and speed of the mocap IK (eq. 10–12) against pink.

On simulated mocap (sot_sim) of paper motions — calibrated from a static half-sitting recording, as
``task-recognition calibrate`` does — the IK of :mod:`task_recognition.mocap_ik` is run frame by frame,
noiseless and at the default noise of ``config/mocap.yaml``. Reported: joint RMS error against the ground
truth over the controlled actuated joints [deg] and the median wall time per frame [ms]. pink
(``pin-pink``, FrameTask per tracked body, same weights, same joint limits, QP by ``quadprog``), the IK most
users would reach for, solves the *same* calibrated frames from the same cold start, warm-started from its own
previous frame and iterated to convergence. The same IK with ``scipy.optimize.least_squares`` in place of
the bounded LM is timed too (the reason the LM is the default). pink is imported here only: the product does not use it.
"""

from __future__ import annotations

import argparse
import json
import time
import warnings
from dataclasses import asdict, dataclass, field, replace

import numpy as np

from ..errors import ConfigError
from ..mocap_ik import IKOptions, MocapIK, load_ik_options
from ..mocap_tracking import solve_recording
from ..robot import RobotModel

DEFAULT_SCENARIOS = "2b,3b"
DEFAULT_DURATION_S = 1.0
PINK_SOLVER = "quadprog"
PINK_MAX_ITERATIONS = 50
PINK_STEP_TOLERANCE = 1e-9  # [rad] ‖Δq‖ below which pink's iterations stop
PINK_DAMPING = 1e-8  # Levenberg-Marquardt regularisation of pink's QP (quadprog needs a positive-definite Hessian)


@dataclass
class IKBenchResult:
    """Numbers of ``bench ik`` (JSON keys are the field names)."""

    median_ms_per_frame: float
    joint_rms_deg_noiseless: float
    joint_rms_deg_noisy: float
    pink_median_ms_per_frame: float
    pink_joint_rms_deg_noiseless: float
    pink_joint_rms_deg_noisy: float
    max_joint_error_deg_noiseless: float
    failed_frames_noiseless: int
    failed_frames_noisy: int
    pink_failed_frames: int
    frames: int
    scenarios: str
    pink_solver: str
    scipy_trf_median_ms_per_frame: float
    scipy_trf_joint_rms_deg_noiseless: float


def controlled_joint_indices(robot: RobotModel) -> np.ndarray:
    """Configuration indices of the actuated joints the robot drives (locked grippers excluded)."""
    model = robot.model
    names = [n for n in robot.actuated_joints if robot.controlled_mask[model.joints[model.getJointId(n)].idx_v] > 0]
    return robot.joint_q_indices(names)


def joint_errors(robot: RobotModel, estimated: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Joint errors (T, n) [rad] of the controlled actuated joints."""
    idx = controlled_joint_indices(robot)
    return estimated[:, idx] - truth[:, idx]


def rms_deg(errors: np.ndarray) -> float:
    return float(np.degrees(np.sqrt(np.mean(errors**2)))) if errors.size else float("nan")


def solve_with_pink(robot: RobotModel, ik: MocapIK, targets_per_frame: list, q_start: np.ndarray) -> tuple[np.ndarray, list[float], int]:
    """pink on the same calibrated frames: configurations (T, nq) (NaN rows where it failed), seconds per frame."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        import pink
        from pink.limits import ConfigurationLimit
        from pink.tasks import FrameTask

    model = robot.model
    data = model.createData()
    limits = [ConfigurationLimit(model)]
    tasks = {
        name: FrameTask(name, position_cost=ik.options.position_weight, orientation_cost=ik.options.orientation_weight)
        for name in ik.bodies
    }
    q = ik.clip_to_limits(q_start)
    out = np.full((len(targets_per_frame), model.nq), np.nan)
    times: list[float] = []
    failed = 0
    for k, targets in enumerate(targets_per_frame):
        start = time.perf_counter()
        if k == 0:
            q = ik.cold_start(targets, q)
        active = []
        for name, target in zip(ik.bodies, targets):
            if target is not None:
                tasks[name].set_target(target)
                active.append(tasks[name])
        try:
            configuration = pink.Configuration(model, data, q)
            for _ in range(PINK_MAX_ITERATIONS):
                velocity = pink.solve_ik(configuration, active, dt=1.0, solver=PINK_SOLVER, damping=PINK_DAMPING, limits=limits)
                configuration.integrate_inplace(velocity, 1.0)
                if np.linalg.norm(velocity) < PINK_STEP_TOLERANCE:
                    break
            q = configuration.q.copy()
            out[k] = q
        except Exception:  # pink raises its own exception types (limits, QP infeasible); counted as failures
            failed += 1
        times.append(time.perf_counter() - start)
    return out, times, failed


@dataclass
class _Tally:
    """Joint errors (per noise label), solve times and failed frames of one IK over the benchmark's frames."""

    errors: dict[str, list[np.ndarray]] = field(default_factory=lambda: {"noiseless": [], "noisy": []})
    times_s: list[float] = field(default_factory=list)
    failed: dict[str, int] = field(default_factory=lambda: {"noiseless": 0, "noisy": 0})

    def add(self, label: str, errors: np.ndarray, times_s: list[float], failed: int) -> None:
        self.errors[label].append(errors)
        self.times_s += times_s
        self.failed[label] += failed

    def rms_deg(self, label: str) -> float:
        return rms_deg(np.vstack(self.errors[label])) if self.errors[label] else float("nan")

    def max_deg(self, label: str) -> float:
        return float(np.degrees(np.abs(np.vstack(self.errors[label])).max()))

    def median_ms(self) -> float:
        return float(np.median(self.times_s) * 1e3) if self.times_s else float("nan")


def _solve_trf(robot: RobotModel, setup, options: IKOptions, chain, truth: np.ndarray, where: str) -> tuple[np.ndarray, list[float], int]:
    """The same IK with ``scipy.optimize.least_squares`` (trf) instead of the bounded LM: errors, times, failures."""
    trf = solve_recording(MocapIK(robot, setup.bodies, replace(options, solver="scipy_trf")), chain.calibration.calibration,
                          chain.recording.times_s, chain.recording.poses, robot.q_reference, where)
    return joint_errors(robot, trf.configurations, truth[trf.ok_mask]), [f.solve_time_s for f in trf.frames], 0


def _solve_pink(robot: RobotModel, setup, options: IKOptions, chain, truth: np.ndarray) -> tuple[np.ndarray, list[float], int]:
    """pink on the chain's calibrated frames (:func:`solve_with_pink`): errors, times, failures."""
    ik = MocapIK(robot, setup.bodies, options)
    targets = [chain.calibration.calibration.apply(setup.bodies, pose) for pose in chain.recording.poses]
    q_pink, times_s, failed = solve_with_pink(robot, ik, targets, robot.q_reference)
    good = np.all(np.isfinite(q_pink), axis=1)
    return joint_errors(robot, q_pink[good], truth[good]), times_s, failed


def run_bench(scenario_ids: list[str], duration_s: float, seed: int, with_pink: bool = True) -> IKBenchResult:
    """Run the benchmark on the paper scenarios ``scenario_ids`` (first ``duration_s`` seconds of each)."""
    from sot_sim.mocap_chain import mocap_chain_full
    from sot_sim.mocap_setup import MocapNoise, load_mocap_setup
    from sot_sim.scenarios import load_scenarios, simulate_scenario

    from ..config import config_file

    scenarios = load_scenarios(config_file("scenarios.yaml"))
    pool = scenarios.load_pool()
    robot = pool.robot
    setup = load_mocap_setup(config_file("mocap.yaml"), robot)
    options: IKOptions = load_ik_options(config_file("mocap_ik.yaml"))
    ours, trf, pink = _Tally(), _Tally(), _Tally()
    frames = 0
    for sid in scenario_ids:
        run = simulate_scenario(scenarios[sid], pool, scenarios, duration_s=duration_s)
        truth = run.result.configurations
        frames += truth.shape[0]
        for label, noise in (("noiseless", MocapNoise.noiseless()), ("noisy", None)):
            chain = mocap_chain_full(run.result.times_s, truth, robot, setup, noise, seed, options, source=f"scenario {sid}")
            ok = chain.ik.ok_mask
            ours.add(label, joint_errors(robot, chain.ik.configurations, truth[ok]), [f.solve_time_s for f in chain.ik.frames],
                     int((~ok).sum()))
            if label == "noiseless":
                trf.add(label, *_solve_trf(robot, setup, options, chain, truth, f"scenario {sid}"))
            if with_pink:
                pink.add(label, *_solve_pink(robot, setup, options, chain, truth))
    return IKBenchResult(
        median_ms_per_frame=ours.median_ms(),
        joint_rms_deg_noiseless=ours.rms_deg("noiseless"),
        joint_rms_deg_noisy=ours.rms_deg("noisy"),
        pink_median_ms_per_frame=pink.median_ms(),
        pink_joint_rms_deg_noiseless=pink.rms_deg("noiseless"),
        pink_joint_rms_deg_noisy=pink.rms_deg("noisy"),
        max_joint_error_deg_noiseless=ours.max_deg("noiseless"),
        failed_frames_noiseless=ours.failed["noiseless"],
        failed_frames_noisy=ours.failed["noisy"],
        pink_failed_frames=sum(pink.failed.values()),
        frames=frames,
        scenarios=",".join(scenario_ids),
        pink_solver=PINK_SOLVER,
        scipy_trf_median_ms_per_frame=trf.median_ms(),
        scipy_trf_joint_rms_deg_noiseless=trf.rms_deg("noiseless"),
    )


def parse_args(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="task-recognition bench ik", description=__doc__.split("\n\n")[0])
    parser.add_argument("--json", action="store_true", help="print the numbers as one JSON object")
    parser.add_argument("--scenarios", default=DEFAULT_SCENARIOS, help=f"comma-separated paper scenario ids (default {DEFAULT_SCENARIOS})")
    parser.add_argument("--duration", type=float, default=DEFAULT_DURATION_S, help=f"seconds of each motion (default {DEFAULT_DURATION_S})")
    parser.add_argument("--seed", type=int, default=0, help="noise seed (default 0)")
    parser.add_argument("--no-pink", action="store_true", help="skip the pink comparison")
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(list(argv or []))
    ids = [s.strip() for s in args.scenarios.split(",") if s.strip()]
    if not ids:
        raise ConfigError("bench ik: --scenarios names no scenario")
    if not args.duration > 0.0:
        raise ConfigError(f"bench ik: --duration must be > 0, got {args.duration}")
    result = run_bench(ids, args.duration, args.seed, with_pink=not args.no_pink)
    if args.json:
        print(json.dumps(asdict(result)))
        return 0
    print(f"mocap IK on {result.frames} frames of scenarios {result.scenarios} (eq. 10-12)")
    print(f"  ours: median {result.median_ms_per_frame:.2f} ms/frame, joint RMS {result.joint_rms_deg_noiseless:.2e} deg noiseless "
          f"(max {result.max_joint_error_deg_noiseless:.2e}), {result.joint_rms_deg_noisy:.3f} deg noisy; "
          f"failed frames {result.failed_frames_noiseless}/{result.failed_frames_noisy}")
    print(f"  pink ({result.pink_solver}): median {result.pink_median_ms_per_frame:.2f} ms/frame, joint RMS "
          f"{result.pink_joint_rms_deg_noiseless:.2e} deg noiseless, {result.pink_joint_rms_deg_noisy:.3f} deg noisy; "
          f"failed frames {result.pink_failed_frames}")
    print(f"  ours with scipy least_squares (trf) instead of the LM: median {result.scipy_trf_median_ms_per_frame:.2f} ms/frame, "
          f"joint RMS {result.scipy_trf_joint_rms_deg_noiseless:.2e} deg noiseless")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
