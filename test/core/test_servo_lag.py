"""Servo lag as bounded global regressors, one per servo group (reverse_control/servo_lag.py): the time-constant
profiles of the robot's servo groups, the lags fitted on a lagged motion, nothing fitted on kinematic data, the
pool entry's errors."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from sot_sim.scenarios import load_scenarios, simulate_scenario
from task_recognition.errors import ConfigError
from task_recognition.motion import prepare_motion
from task_recognition.pool import TaskPool, load_pool, servo_profiles
from task_recognition.reverse_control import recognize
from task_recognition.reverse_control.kinematics import pool_kinematics
from task_recognition.reverse_control.regularisation import regularisation_columns
from task_recognition.reverse_control.row_space import RowSpace
from task_recognition.robot import reflected_inertia

LAG_S = 0.05  # time constant of the slowest servo of the lagged motion (every group)


def _true_set_space(trajectory, pool: TaskPool, names: list[str], with_lag: bool) -> RowSpace:
    """Row space of the support and ``names`` on every sample, with the servo lag's columns or without any."""
    motion = prepare_motion(trajectory, pool.robot, pool.support.frame_id)
    kin = pool_kinematics(motion, pool)
    reg = regularisation_columns(motion, pool)
    lags = reg.lags
    columns, upper = (reg.columns[:, :, -lags:], reg.upper[-lags:]) if with_lag else (None, None)
    space = RowSpace(motion.velocities, motion.weights_s, columns, upper).added(kin.support)
    for name in names:
        space = space.added(kin.jacobians[name])
    return space


def _lagged(trajectory, pool: TaskPool, tau_s):
    """The joints of ``trajectory`` through first-order servos q̇ = (q_r − q) / τ_j, τ_j = τ_g s_j in servo group
    g (``tau_s``: one time constant per group, or one for all; exact discretisation of each step), the base left to
    the support sole."""
    lag = pool.servo_lag
    tau_g = np.broadcast_to(np.asarray(tau_s, dtype=float), (len(lag.groups),))
    profile = (tau_g @ lag.profiles)[pool.robot.model.nv - trajectory.positions.shape[1]:]
    tau = np.maximum(profile, 1e-9)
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


def test_each_group_s_profile_is_the_square_root_of_its_servos_reflected_inertia_relative_to_its_largest(pool: TaskPool):
    """The pool's groups (legs, upper body) split the driven joints; within each, s_j = √(I_j / I_max,g) (link
    inertia and the SRDF's rotor armature), 0 outside it, on the free flyer and on the locked grippers."""
    lag, robot = pool.servo_lag, pool.robot
    assert lag.groups == ("legs", "upper_body") and lag.profiles.shape == (2, robot.model.nv)
    inertia = reflected_inertia(robot, robot.srdf_path)
    driven = (robot.controlled_mask > 0.0) & (np.arange(robot.model.nv) >= 6)
    members = lag.profiles > 0.0
    assert np.array_equal(members.sum(axis=0), driven.astype(int))  # every driven joint in exactly one group
    for group, profile in zip(lag.groups, lag.profiles):
        joints = [robot.model.names[j] for j in range(2, robot.model.njoints)
                  if profile[robot.model.joints[j].idx_v] > 0.0]
        assert all(name.startswith("leg") == (group == "legs") for name in joints)
        assert np.max(profile) == 1.0
        np.testing.assert_allclose(profile[profile > 0], np.sqrt(inertia[profile > 0] / np.max(inertia[profile > 0])),
                                   rtol=1e-12)
    armature = inertia - np.diag(__import__("pinocchio").crba(robot.model, robot.model.createData(), robot.q_reference))
    assert np.max(armature[driven]) > 0.0  # Talos' SRDF carries rotor parameters


def test_without_groups_one_profile_spans_every_driven_joint(tmp_path: Path, config_dir: Path):
    """A ``servo_lag`` entry without ``groups``: one group, s_j = √(I_j / I_max) over every driven joint."""
    pool = _pool_with_lag(tmp_path, config_dir, "{max_time_constant_s: 0.1}")
    lag, robot = pool.servo_lag, pool.robot
    inertia = reflected_inertia(robot, robot.srdf_path)
    driven = (robot.controlled_mask > 0.0) & (np.arange(robot.model.nv) >= 6)
    assert lag.profiles.shape == (1, robot.model.nv) and np.all(lag.profiles[0, ~driven] == 0.0)
    np.testing.assert_allclose(lag.profiles[0, driven], np.sqrt(inertia[driven] / np.max(inertia[driven])), rtol=1e-12)


def test_servo_groups_of_different_stiffness_are_fitted_each(pool: TaskPool, run_2a):
    """Motion 2a through first-order servos of 30 ms in the legs and 80 ms in the upper body (softer upper-body
    servos): each group's fitted time constant is its servos' (within 15 %), and the two groups leave less than
    one time constant for every servo does (the pool without groups)."""
    lagged = _lagged(run_2a.trajectory(pool.robot.actuated_joints, pool.robot.root_nq), pool, [0.03, 0.08])
    truth = ["right_grab", "com", "two_feet"]
    fitted = _true_set_space(lagged, pool, truth, with_lag=True)
    np.testing.assert_allclose(fitted.coefficients()[-2:], [0.03, 0.08], rtol=0.15)
    one = replace(pool, servo_lag=replace(pool.servo_lag, groups=("servos",), profiles=servo_profiles(pool.robot, [[""]])))
    assert fitted.residual_norm() < 0.7 * _true_set_space(lagged, one, truth, with_lag=True).residual_norm()


def test_the_lag_of_servos_with_the_profile_is_fitted_and_explains_what_the_true_set_leaves(pool: TaskPool, run_2a):
    """Motion 2a through first-order servos of 50 ms (slowest joint of each group): the fitted time constants are
    the servos' (upper body, where 2a moves, within 10 %; legs within 30 %), and with them the true set leaves
    about a quarter of what it leaves without (the rest: the first-order model of a discrete lag, the light joints'
    time constants of a few samples)."""
    lagged = _lagged(run_2a.trajectory(pool.robot.actuated_joints, pool.robot.root_nq), pool, LAG_S)
    truth = ["right_grab", "com", "two_feet"]
    plain = _true_set_space(lagged, pool, truth, with_lag=False)
    fitted = _true_set_space(lagged, pool, truth, with_lag=True)
    legs, upper_body = fitted.coefficients()[-2:]
    assert upper_body == pytest.approx(LAG_S, rel=0.1)
    assert legs == pytest.approx(LAG_S, rel=0.3)  # the legs move little in 2a (the CoM only): less well determined
    assert fitted.residual_norm() < 0.35 * plain.residual_norm()


def test_kinematic_motions_fit_no_lag(pool: TaskPool, run_2a):
    """The commanded motion itself: the true set explains it with τ ≈ 0, and no servo lag is reported."""
    trajectory = run_2a.trajectory(pool.robot.actuated_joints, pool.robot.root_nq)
    fitted = _true_set_space(trajectory, pool, ["right_grab", "com", "two_feet"], with_lag=True)
    assert np.all(fitted.coefficients()[-2:] < 1e-4)
    result = recognize(trajectory, pool)
    assert sorted(result.names) == ["com", "right_grab", "two_feet"] and result.explained
    assert result.regularisation is None or "servo_lag" not in result.regularisation


def _pool_with_lag(tmp_path: Path, config_dir: Path, entry: str) -> TaskPool:
    text = (config_dir / "task_pool.yaml").read_text()
    head = text[: text.index("servo_lag:")]
    (tmp_path / "pool.yaml").write_text(head.replace("robot: robot.yaml", f"robot: {config_dir / 'robot.yaml'}") + f"servo_lag: {entry}\n")
    return load_pool(tmp_path / "pool.yaml")


@pytest.mark.parametrize("entry", ["{max_time_constant_s: -0.1}", "{max_time_constant_s: .inf}", "{tau: 0.1}", "0.1",
                                   "{max_time_constant_s: true}", "{max_time_constant_s: 0.1, gains: {}}"])
def test_a_bad_servo_lag_entry_is_a_one_line_config_error(tmp_path: Path, config_dir: Path, entry: str):
    with pytest.raises(ConfigError, match=r"servo_lag: .*max_time_constant_s") as err:
        _pool_with_lag(tmp_path, config_dir, entry)
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("groups", ["{legs: [leg]}", "{legs: [leg], all: [leg, torso, arm, head]}", "[leg, arm]",
                                    "{legs: [leg], rest: [torso, arm, head], none: [wheel]}", "{legs: []}"])
def test_servo_groups_that_do_not_split_the_driven_joints_are_a_one_line_config_error(tmp_path: Path, config_dir: Path,
                                                                                      groups: str):
    """A driven joint in no group or in two, an empty group, or groups that are not name → prefixes."""
    with pytest.raises(ConfigError, match=r"servo_lag: .*group") as err:
        _pool_with_lag(tmp_path, config_dir, f"{{max_time_constant_s: 0.1, groups: {groups}}}")
    assert "\n" not in str(err.value)


def test_a_lagged_motion_is_recognised_and_never_explained_by_the_lag(pool: TaskPool, run_2a):
    """Motion 2a through first-order servos of 50 ms: the true set, with the lag reported, but not explained —
    the noise floor is that of exact kinematics, and what only the fitted lag explains is model error."""
    lagged = _lagged(run_2a.trajectory(pool.robot.actuated_joints, pool.robot.root_nq), pool, LAG_S)
    result = recognize(lagged, pool)
    assert sorted(result.names) == ["com", "right_grab", "two_feet"]
    assert not result.explained
    lag = result.regularisation["servo_lag"]
    assert lag["groups"]["upper_body"] == pytest.approx(LAG_S, rel=0.1) and lag["groups"]["legs"] == pytest.approx(LAG_S, rel=0.3)
    assert lag["time_constant_s"] == max(lag["groups"].values())  # the slowest group's


def test_the_lag_is_fitted_on_exact_data_only(pool: TaskPool, run_2a):
    """On smoothed (noisy) data q̈ is the second derivative of the measurement noise: the lag's columns are not
    among the regressors there (mocap 2 mm seed 1, paper motion 1: +chest reported explained with it), while the
    same motion without noise has them, as the last columns (one per servo group)."""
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
    assert with_lag.columns.shape[2] == len(with_lag.upper) == 1 + len(with_lag.references) + len(pool.servo_lag.groups)
    assert np.all(with_lag.upper[-with_lag.lags:] == pool.servo_lag.max_time_constant_s)
