"""Recognition of motions made the way real whole-body controllers make them (issue 9): a posture task
accounted for as regularisation, joints at their bounds, the result saying when the pool does not explain the
motion, and what each task alone explains."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sot_sim.pink_motion import PinkMotion, PinkTaskSpec, simulate_pink
from sot_sim.pink_random import pink_truth
from sot_sim.scenarios import Scenario, TargetKind, TargetSpec, TaskSpec, load_scenarios, simulate_scenario
from task_recognition.pool import TaskPool
from task_recognition.reverse_control import recognize
from task_recognition.reverse_control.regularisation import regularisation_columns
from task_recognition.reverse_control.row_space import RowSpace, regularised_residual
from task_recognition.stack import JointLimitMode

REACH = {"translation": [0.15, -0.05, 0.1]}


def _task(name: str, gain: float, offset: dict | None, **kwargs) -> PinkTaskSpec:
    target = TargetSpec(TargetKind.HOLD) if offset is None else TargetSpec(TargetKind.RELATIVE, offset=offset)
    return PinkTaskSpec(TaskSpec(name, gain, target), **kwargs)


def _trajectory(run, pool: TaskPool):
    return run.trajectory(pool.robot.actuated_joints, pool.robot.root_nq)


def test_bounded_least_squares_of_the_regularisation_is_exact():
    """min over 0 ≤ c ≤ upper of ‖r − D c‖² from the moments: the interior optimum, and bounds where it lies outside."""
    rng = np.random.default_rng(0)
    d = rng.normal(size=(50, 2))
    r = d @ np.array([0.4, 2.0]) + 1e-3 * rng.normal(size=50)
    x = np.column_stack([r, d])
    value, coef = regularised_residual(x.T @ x, np.array([1.0, np.inf]))
    np.testing.assert_allclose(coef, np.linalg.lstsq(d, r, rcond=None)[0], rtol=1e-9)
    assert value == pytest.approx(float(np.sum((r - d @ coef) ** 2)), rel=1e-9)
    x = np.column_stack([d @ np.array([3.0, -1.0]), d])  # outside the box: c₁ = 1 at its bound, c₂ = 0 at its bound
    value, coef = regularised_residual(x.T @ x, np.array([1.0, np.inf]))
    grid = [(a, b) for a in np.linspace(0, 1, 101) for b in np.linspace(0, 3, 301)]
    best = min(float(np.sum((x[:, 0] - d @ np.array(g)) ** 2)) for g in grid)
    assert value <= best + 1e-9 and 0.0 <= coef[0] <= 1.0 and coef[1] >= 0.0


@pytest.mark.parametrize("posture_cost", [None, 0.02])
def test_pink_motion_with_and_without_a_posture_task_is_recognised_with_the_default_pool(pool: TaskPool, posture_cost):
    """A weighted QP with a low-cost PostureTask toward the start posture: the posture is accounted for (reported
    as regularisation with its gain, never as a task); without it, no regularisation is reported."""
    tasks = (_task("right_grab", 3.0, REACH, cost=2.0), _task("chest", 2.0, None, cost=1.0))
    run = simulate_pink(PinkMotion(tasks, 1.0, posture_cost=posture_cost, posture_gain=1.5), pool)
    truth = pink_truth(run, pool).tasks
    result = recognize(_trajectory(run, pool), pool)
    assert sorted(result.names) == sorted(truth)
    assert result.explained and "posture" not in result.names
    if posture_cost is None:
        assert result.regularisation is None
    else:
        assert result.regularisation["name"] == "posture" and result.regularisation["reference"] == "first_sample"
        assert result.regularisation["gain"] == pytest.approx(1.5, rel=0.02)
        assert json.loads(json.dumps(result.to_dict()))["regularisation"]["gain"] == pytest.approx(1.5, rel=0.02)


def test_stack_with_a_posture_level_is_recognised_and_its_gain_recovered(pool: TaskPool):
    """sot_sim's stack with a lowest-priority posture level: the tasks exactly, the posture gain to 1 %."""
    stack = (
        TaskSpec("left_grab", 2.0, TargetSpec(TargetKind.RELATIVE, offset={"translation": [0.2, 0.1, 0.1]})),
        TaskSpec("com", 2.0, TargetSpec(TargetKind.HOLD)),
    )
    run = simulate_scenario(Scenario("posture", stack, duration_s=2.0, posture_gain=0.8), pool)
    result = recognize(_trajectory(run, pool), pool)
    assert sorted(result.names) == ["com", "left_grab"] and result.explained
    assert result.regularisation["gain"] == pytest.approx(0.8, rel=0.01)


def test_regularisation_has_no_capacity_to_explain_a_missing_task(pool: TaskPool, config_dir):
    """The posture's global unknowns explain almost nothing of a task's motion, and the servo lag's bounded
    unknowns (one per servo group, each joint in one group) at most what their bound allows: along a missing task
    of gain λ (q̈ = −λ q̇), q̇ + τ_g q̈ keeps at least (1 − τ_max λ)² of its energy on every joint. The true set
    without one of its tasks stays far above the floor."""
    scenarios = load_scenarios(config_dir / "scenarios.yaml")
    run = simulate_scenario(scenarios["2a"], pool, scenarios)  # right_grab (gain 2.0), com, two_feet
    result = recognize(_trajectory(run, pool), pool)
    from task_recognition.motion import prepare_motion
    from task_recognition.reverse_control.kinematics import pool_kinematics

    motion = prepare_motion(_trajectory(run, pool), pool.robot, pool.support.frame_id)
    kin = pool_kinematics(motion, pool)
    reg = regularisation_columns(motion, pool)
    assert reg.lag and reg.posture_columns == reg.columns.shape[2] - reg.lags

    def residual(columns, upper):
        return RowSpace(motion.velocities, motion.weights_s, columns, upper).added(kin.support).added(kin.jacobians["com"]).residual_norm()

    plain = residual(None, None)
    posture = reg.posture_columns
    assert residual(reg.columns[:, :, :posture], reg.upper[:posture]) > 0.9 * plain
    keeps = (1.0 - pool.servo_lag.max_time_constant_s * 2.0) ** 2
    assert residual(reg.columns, reg.upper) > 0.9 * keeps * plain
    assert sorted(result.names) == ["com", "right_grab", "two_feet"] and result.explained


def test_joints_locked_at_their_limits_do_not_make_the_recognizer_invent_tasks(pool: TaskPool):
    """A stack that locks joints reaching their position limits (SoT-style): the limits take the locked joints'
    motion, the recognised set is the stack's, and the result says which joints were at a bound."""
    stack = (TaskSpec("right_grab", 3.0, TargetSpec(TargetKind.RELATIVE, offset={"translation": [0.0, 0.3, 0.3]})),
             TaskSpec("com", 2.0, TargetSpec(TargetKind.HOLD)))
    free = simulate_scenario(Scenario("free", stack, duration_s=1.5), pool)
    assert free.max_limit_margin_rad(pool) < -0.1  # without limit handling the joints leave their range
    locked = simulate_scenario(Scenario("locked", stack, duration_s=1.5, joint_limits=JointLimitMode.LOCK), pool)
    result = recognize(_trajectory(locked, pool), pool)
    assert sorted(result.names) == ["com", "right_grab"] and result.explained
    assert any(w.startswith("joint limits: 3 joint(s)") for w in result.warnings)


def test_a_motion_of_a_task_outside_the_pool_is_reported_unexplained(pool: TaskPool, config_dir):
    """Drop the right hand's tasks from the pool: the result says the motion is not explained, with the share
    left, instead of a confident answer."""
    scenarios = load_scenarios(config_dir / "scenarios.yaml")
    run = simulate_scenario(scenarios["2a"], pool, scenarios)  # right_grab, com, two_feet
    reduced = pool.without(["right_grab", "right_screw"])
    result = recognize(_trajectory(run, pool), reduced)
    assert not result.explained
    assert result.unexplained_share > 1e3 * result.epsilon / result.motion_norm
    doc = result.to_dict()
    assert doc["explained"] is False and doc["unexplained_share"] == pytest.approx(result.unexplained_share)


def test_each_task_carries_the_share_of_the_motion_it_alone_explains(pool: TaskPool, config_dir):
    """share = (R(set without the task) − R(set)) / ∫‖q̇‖² dt, in (0, 1], in the JSON too."""
    scenarios = load_scenarios(config_dir / "scenarios.yaml")
    run = simulate_scenario(scenarios["5b"], pool, scenarios)
    result = recognize(_trajectory(run, pool), pool)
    assert result.explained
    for task in result.tasks:
        assert 0.0 < task.share <= 1.0
    assert all(t["share"] == task.share for t, task in zip(result.to_dict()["tasks"], result.tasks))


def test_a_set_explained_on_the_selection_samples_only_is_kept_flagged_when_every_sample_reaches_its_floor_with_more(pool: TaskPool):
    """pink + joint limits, seed 1, motion 034: the true set explains the selection's samples to their floor but
    not every sample (0.08 % of the motion is left between them). Selected again on every sample, the fixed point
    reaches that floor only with tasks fitted to what lies between the selection samples: the first set is kept,
    and the result says that it is not explained, and where. (Motion 002 was this case until the chatter samples
    short of their bound were found to be at it: its true set is now explained on every sample.)"""
    from task_recognition.bench.families import load_family

    family = load_family("pink+limits")
    spec = next(s for s in family.specs(35, 1) if s.name.endswith("034"))
    motion = family.build(spec, pool)
    result = recognize(motion.trajectory, pool)
    assert sorted(result.names) == sorted(motion.truth) == ["com", "head", "left_screw"]
    assert not result.explained
    assert any("left unexplained between the selection samples" in w for w in result.warnings)
