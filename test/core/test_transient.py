"""The start-up transient (reverse_control/transient.py): on a servo-tracked motion from rest each servoed joint is
left out until its speed stops rising (never past 3 τ_max), the result says so and leaves less unexplained; on a
kinematic motion nothing changes, also on one commanded to start from rest that fits a significant lag."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from sot_sim.scenarios import load_scenarios, simulate_scenario
from task_recognition.bench.live_stream import min_jerk
from task_recognition.motion import prepare_motion
from task_recognition.pool import TaskPool
from task_recognition.reverse_control import recognize
from task_recognition.reverse_control.pipeline import RecognitionOptions
from task_recognition.reverse_control.transient import CATCH_UP_TIME_CONSTANTS, catch_up_mask, lagged, starts_from_rest
from task_recognition.trajectory import JointTrajectory

SLOWEST_S = 0.08  # time constant 2/ω of the slowest servo of the servoed motion
SUBSTEPS = 10  # servo steps per sample


def _servoed(trajectory, pool: TaskPool, tau_s: float):
    """The joints of ``trajectory`` through critically damped servos q̈ = ω² (q_r − q) − 2ω q̇
    (ω_j = 2 / τ_j, τ_j = τ s_j, the reference held linear between samples), from rest at its first posture; the
    base left to the support sole."""
    profile = pool.servo_lag.profiles.max(axis=0)[pool.robot.model.nv - trajectory.positions.shape[1]:]
    servoed = profile > 0.0
    omega = 2.0 / np.maximum(tau_s * profile[servoed], 1e-9)
    ref = trajectory.positions[:, servoed]
    q, v = ref[0].copy(), np.zeros(ref.shape[1])
    out = trajectory.positions.copy()
    for k in range(1, len(ref)):
        h = (trajectory.times_s[k] - trajectory.times_s[k - 1]) / SUBSTEPS
        for i in range(1, SUBSTEPS + 1):
            target = ref[k - 1] + (ref[k] - ref[k - 1]) * i / SUBSTEPS
            v = v + h * (omega**2 * (target - q) - 2.0 * omega * v)
            q = q + h * v
        out[k, servoed] = q
    return replace(trajectory, positions=out, base_poses=None)


@pytest.fixture(scope="module")
def run_2a():
    root = Path(__file__).resolve().parents[2]
    from task_recognition.pool import load_pool

    pool = load_pool(root / "config" / "task_pool.yaml")
    scenarios = load_scenarios(root / "config" / "scenarios.yaml")
    return simulate_scenario(scenarios["2a"], pool, scenarios)  # right_grab, com, two_feet


def test_each_joint_is_left_out_until_its_speed_stops_rising(pool: TaskPool, run_2a):
    """Servoed from rest: a servoed joint is masked exactly on the samples before its speed first drops, never
    past 3 τ_max (the pool's bound) from the start; the free flyer and the joints without a servo are never masked."""
    trajectory = _servoed(run_2a.trajectory(pool.robot.actuated_joints, pool.robot.root_nq), pool, SLOWEST_S)
    motion = prepare_motion(trajectory, pool.robot, pool.support.frame_id)
    servoed = pool.servo_lag.profiles.max(axis=0) > 0.0
    mask = catch_up_mask(motion, pool)
    assert mask is not None and np.all(mask[:, ~servoed] == 1.0)
    speed = np.abs(motion.velocities)
    horizon = np.count_nonzero(motion.times_s < CATCH_UP_TIME_CONSTANTS * pool.servo_lag.max_time_constant_s - 1e-9)
    for j in np.flatnonzero(servoed):
        drops = np.flatnonzero(speed[1:, j] < speed[:-1, j])
        first = min(int(drops[0]) if drops.size else motion.n_samples, horizon)
        assert np.all(mask[:first, j] == 0.0) and np.all(mask[first:, j] == 1.0), j
    assert np.count_nonzero(mask == 0.0) > 0


def test_a_motion_already_moving_at_its_first_sample_loses_nothing(pool: TaskPool, run_2a):
    """The servoed 2a from 0.2 s on: its servos track already (first speed above half the peak), no sample of
    any joint is left out."""
    trajectory = _servoed(run_2a.trajectory(pool.robot.actuated_joints, pool.robot.root_nq), pool, SLOWEST_S)
    moving = prepare_motion(trajectory.slice(40, trajectory.n_samples), pool.robot, pool.support.frame_id)
    assert not starts_from_rest(moving) and catch_up_mask(moving, pool) is None


def test_a_servoed_motion_is_analysed_from_when_each_joint_caught_up_and_says_so(pool: TaskPool, run_2a):
    """2a through critically damped servos (slowest 80 ms) from rest: the whole-motion analysis finds the lag
    significant, so the joints are left out until they caught up; the result names the span (at most 3 τ_max),
    warns, finds the true set and leaves less of the motion unexplained than the whole-motion analysis."""
    trajectory = _servoed(run_2a.trajectory(pool.robot.actuated_joints, pool.robot.root_nq), pool, SLOWEST_S)
    whole = recognize(trajectory, pool, RecognitionOptions(catch_up=False))
    assert "servo_lag" in whole.regularisation
    result = recognize(trajectory, pool)
    assert sorted(result.names) == ["com", "right_grab", "two_feet"]
    lag = result.regularisation["servo_lag"]
    assert 0.0 < lag["catch_up_s"] <= CATCH_UP_TIME_CONSTANTS * pool.servo_lag.max_time_constant_s + 1e-9
    assert any(w.startswith("start-up transient") for w in result.warnings)
    assert result.unexplained_share < 0.5 * whole.unexplained_share
    assert not whole.explained and not result.explained  # leaving the transient out never makes it explained


def test_a_kinematic_motion_is_analysed_as_before(pool: TaskPool, run_2a):
    """The commanded motion itself (no servo, no significant lag): the result is the whole-motion analysis's."""
    trajectory = run_2a.trajectory(pool.robot.actuated_joints, pool.robot.root_nq)
    result = recognize(trajectory, pool)
    assert result.to_dict() == recognize(trajectory, pool, RecognitionOptions(catch_up=False)).to_dict()
    assert not any(w.startswith("start-up transient") for w in result.warnings)


def test_a_kinematic_motion_commanded_to_accelerate_from_rest_is_not_taken_for_servos_catching_up(pool: TaskPool, run_2a):
    """2a's min-jerk return to its first posture, as ``bench latency``'s stream plays it (kinematic, 1.5 s at
    200 Hz): it starts from rest and the whole-motion analysis fits a significant lag (the pool cannot explain the
    return), but every joint accelerates until the middle of the motion, past 3 τ_max, not as a servo catching up
    with a reference at full speed: no joint is left out and the result is the whole-motion analysis's, with no
    start-up warning (before the gate: analysed again with every joint cut at 3 τ_max, another set)."""
    start = run_2a.trajectory(pool.robot.actuated_joints, pool.robot.root_nq)
    first, last = start.positions[0], start.positions[-1]
    positions = np.vstack([last[None], min_jerk(last, first, 300)])
    trajectory = JointTrajectory(np.arange(positions.shape[0]) / 200.0, list(start.joint_names), positions)
    motion = prepare_motion(trajectory, pool.robot, pool.support.frame_id)
    whole = recognize(trajectory, pool, RecognitionOptions(catch_up=False))
    assert starts_from_rest(motion) and lagged(whole, pool)  # what sent it through the second analysis
    assert catch_up_mask(motion, pool) is None
    result = recognize(trajectory, pool)
    assert result.to_dict() == whole.to_dict()
    assert not any(w.startswith("start-up transient") for w in result.warnings)
