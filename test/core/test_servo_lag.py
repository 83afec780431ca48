"""Servo lag as one bounded global regressor (reverse_control/servo_lag.py): the time-constant profile of the
robot's servos, the lag fitted on a lagged motion, nothing fitted on kinematic data, the pool entry's errors."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from sot_sim.scenarios import load_scenarios, simulate_scenario
from task_recognition.errors import ConfigError
from task_recognition.motion import prepare_motion
from task_recognition.pool import TaskPool, load_pool
from task_recognition.reverse_control import recognize
from task_recognition.reverse_control.kinematics import pool_kinematics
from task_recognition.reverse_control.regularisation import regularisation_columns
from task_recognition.reverse_control.row_space import RowSpace
from task_recognition.robot import reflected_inertia

LAG_S = 0.05  # time constant of the slowest servo of the lagged motion


def _true_set_space(trajectory, pool: TaskPool, names: list[str], with_lag: bool) -> RowSpace:
    """Row space of the support and ``names`` on every sample, with the servo lag's column or without any."""
    motion = prepare_motion(trajectory, pool.robot, pool.support.frame_id)
    kin = pool_kinematics(motion, pool)
    reg = regularisation_columns(motion, pool)
    columns, upper = (reg.columns[:, :, -1:], reg.upper[-1:]) if with_lag else (None, None)
    space = RowSpace(motion.velocities, motion.weights_s, columns, upper).added(kin.support)
    for name in names:
        space = space.added(kin.jacobians[name])
    return space


def _lagged(trajectory, pool: TaskPool, tau_s: float):
    """The joints of ``trajectory`` through first-order servos q̇ = (q_r − q) / τ_j, τ_j = τ s_j (exact
    discretisation of each step), the base left to the support sole."""
    profile = pool.servo_lag.profile[pool.robot.model.nv - trajectory.positions.shape[1]:]
    tau = np.maximum(tau_s * profile, 1e-9)
    q = trajectory.positions.copy()
    for k in range(1, len(q)):
        alpha = 1.0 - np.exp(-(trajectory.times_s[k] - trajectory.times_s[k - 1]) / tau)
        q[k] = q[k - 1] + alpha * (trajectory.positions[k] - q[k - 1])
    return replace(trajectory, positions=q, base_poses=None)


@pytest.fixture(scope="module")
def run_2a():
    pool = load_pool(Path(__file__).resolve().parents[2] / "config" / "task_pool.yaml")
    scenarios = load_scenarios(Path(__file__).resolve().parents[2] / "config" / "scenarios.yaml")
    return simulate_scenario(scenarios["2a"], pool, scenarios)  # right_grab, com, two_feet


def test_the_profile_is_the_square_root_of_each_servo_s_reflected_inertia_relative_to_the_largest(pool: TaskPool):
    """s_j = √(I_j / I_max) on the driven joints (link inertia and the SRDF's rotor armature), 0 on the free flyer
    and the locked grippers."""
    profile, robot = pool.servo_lag.profile, pool.robot
    inertia = reflected_inertia(robot, robot.srdf_path)
    driven = (robot.controlled_mask > 0.0) & (np.arange(robot.model.nv) >= 6)
    assert np.all(profile[~driven] == 0.0) and np.max(profile) == 1.0
    np.testing.assert_allclose(profile[driven], np.sqrt(inertia[driven] / np.max(inertia[driven])), rtol=1e-12)
    armature = inertia - np.diag(__import__("pinocchio").crba(robot.model, robot.model.createData(), robot.q_reference))
    assert np.max(armature[driven]) > 0.0  # Talos' SRDF carries rotor parameters


def test_the_lag_of_servos_with_the_profile_is_fitted_and_explains_what_the_true_set_leaves(pool: TaskPool, run_2a):
    """Motion 2a through first-order servos of 50 ms (slowest joint): the fitted time constant is the servos'
    (within 10 %), and with it the true set leaves about a quarter of what it leaves without it (the rest: the
    first-order model of a discrete lag, the light joints' time constants of a few samples)."""
    lagged = _lagged(run_2a.trajectory(pool.robot.actuated_joints, pool.robot.root_nq), pool, LAG_S)
    truth = ["right_grab", "com", "two_feet"]
    plain = _true_set_space(lagged, pool, truth, with_lag=False)
    fitted = _true_set_space(lagged, pool, truth, with_lag=True)
    assert fitted.coefficients()[-1] == pytest.approx(LAG_S, rel=0.1)
    assert fitted.residual_norm() < 0.35 * plain.residual_norm()


def test_kinematic_motions_fit_no_lag(pool: TaskPool, run_2a):
    """The commanded motion itself: the true set explains it with τ ≈ 0, and no servo lag is reported."""
    trajectory = run_2a.trajectory(pool.robot.actuated_joints, pool.robot.root_nq)
    fitted = _true_set_space(trajectory, pool, ["right_grab", "com", "two_feet"], with_lag=True)
    assert fitted.coefficients()[-1] < 1e-4
    result = recognize(trajectory, pool)
    assert sorted(result.names) == ["com", "right_grab", "two_feet"] and result.explained
    assert result.regularisation is None or "servo_lag" not in result.regularisation


@pytest.mark.parametrize("entry", ["{max_time_constant_s: -0.1}", "{max_time_constant_s: .inf}", "{tau: 0.1}", "0.1",
                                   "{max_time_constant_s: true}"])
def test_a_bad_servo_lag_entry_is_a_one_line_config_error(tmp_path: Path, config_dir: Path, entry: str):
    text = (config_dir / "task_pool.yaml").read_text()
    head = text[: text.index("servo_lag:")]
    (tmp_path / "pool.yaml").write_text(head.replace("robot: robot.yaml", f"robot: {config_dir / 'robot.yaml'}") + f"servo_lag: {entry}\n")
    with pytest.raises(ConfigError, match=r"servo_lag: .*max_time_constant_s") as err:
        load_pool(tmp_path / "pool.yaml")
    assert "\n" not in str(err.value)


def test_a_lagged_motion_is_recognised_and_never_explained_by_the_lag(pool: TaskPool, run_2a):
    """Motion 2a through first-order servos of 50 ms: the true set, with the lag reported, but not explained —
    the noise floor is that of exact kinematics, and what only the fitted lag explains is model error."""
    lagged = _lagged(run_2a.trajectory(pool.robot.actuated_joints, pool.robot.root_nq), pool, LAG_S)
    result = recognize(lagged, pool)
    assert sorted(result.names) == ["com", "right_grab", "two_feet"]
    assert not result.explained
    assert result.regularisation["servo_lag"]["time_constant_s"] == pytest.approx(LAG_S, rel=0.1)


def test_the_lag_is_fitted_on_exact_data_only(pool: TaskPool, run_2a):
    """On smoothed (noisy) data q̈ is the second derivative of the measurement noise: the lag's column is not
    among the regressors there (mocap 2 mm seed 1, paper motion 1: +chest reported explained with it), while the
    same motion without noise has it, as the last column."""
    trajectory = run_2a.trajectory(pool.robot.actuated_joints, pool.robot.root_nq)
    exact = prepare_motion(trajectory, pool.robot, pool.support.frame_id)
    rng = np.random.default_rng(0)
    noise = rng.normal(0.0, 2e-3, trajectory.positions.shape)
    noisy_trajectory = replace(trajectory, positions=trajectory.positions + noise)
    noisy = prepare_motion(noisy_trajectory, pool.robot, pool.support.frame_id)
    assert not exact.smoothed and noisy.smoothed
    with_lag, without = regularisation_columns(exact, pool), regularisation_columns(noisy, pool)
    assert with_lag.lag and not without.lag
    # the posture's columns: F and one per distinct reference; the lag's, last, bounded by τ_max
    assert without.columns.shape[2] == len(without.upper) == 1 + len(without.references)
    assert with_lag.columns.shape[2] == len(with_lag.upper) == 2 + len(with_lag.references)
    assert with_lag.upper[-1] == pool.servo_lag.max_time_constant_s
