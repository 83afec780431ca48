"""Properties of the stack of tasks (eqs. 1, 3, 4) that the simulated motions and the recognizer rely on."""

from __future__ import annotations

import numpy as np
import pytest

from task_recognition.configuration import Configuration
from task_recognition.pool import TaskPool
from task_recognition.stack import JointLimitMode, SimulationResult, StackLevel, StackOfTasks, damped_pinv

RATE_HZ = 100.0


def _stack(pool: TaskPool, levels: list[tuple[str, float, dict | None]]) -> StackOfTasks:
    """Levels ``(task, gain, offset)`` from the reference posture; offset None = hold the initial value."""
    conf0 = Configuration(pool.robot, pool.robot.q_reference)
    pool.support.hold(conf0)
    out = []
    for name, gain, offset in levels:
        task = pool[name]
        value = task.current_value(conf0)
        task.set_target(value if offset is None else task.offset_target(value, offset))
        out.append(StackLevel(task, gain))
    return StackOfTasks(pool.robot, out, support=pool.support)


FEASIBLE = [
    ("right_grab", 3.0, {"translation": [0.15, 0.0, 0.1]}),
    ("gaze", 4.0, {"point": [1.5, -0.3, 1.0]}),
    ("com", 2.0, None),
    ("two_feet", 2.0, None),
]


@pytest.fixture()
def feasible(pool: TaskPool) -> tuple[StackOfTasks, SimulationResult]:
    stack = _stack(pool, FEASIBLE)
    return stack, stack.simulate(pool.robot.q_reference, 2.0, RATE_HZ)


def test_each_task_converges_to_its_target_in_a_feasible_stack(feasible) -> None:
    """With compatible tasks every error decays to < 1 % of its initial norm (hold tasks stay ~0)."""
    stack, result = feasible
    for level in stack.all_levels():
        errors = np.linalg.norm(result.task_errors[level.task.name], axis=1)
        assert errors[-1] <= max(0.01 * errors[0], 1e-5), level.task.name
    assert result.limit_violations == []


def test_compatible_tasks_follow_their_reference_velocity_at_every_sample(pool: TaskPool, feasible) -> None:
    """J_i q̇ = ė*_i = -λ_i e_i for every level (support included) at every sample (eq. 1)."""
    stack, result = feasible
    data = pool.robot.model.createData()
    for k in range(0, len(result.times_s), 10):
        conf = Configuration(pool.robot, result.configurations[k], data)
        for level in stack.all_levels():
            achieved = level.task.compute_jacobian(conf) @ result.velocities[k]
            reference = -level.gain * level.task.compute_error(conf)
            np.testing.assert_allclose(achieved, reference, atol=1e-7, err_msg=f"{level.task.name} at sample {k}")


def test_velocity_lies_in_the_row_space_of_the_stacked_jacobians(pool: TaskPool, feasible) -> None:
    """q̇ = Π q̇ with Π the projector on the row space of the stacked (masked) Jacobians; a random velocity is not."""
    stack, result = feasible
    rng = np.random.default_rng(0)
    mask = np.diag(pool.robot.controlled_mask)
    for k in (0, 50, 150):
        conf = Configuration(pool.robot, result.configurations[k])
        jac = np.vstack([lvl.task.compute_jacobian(conf) for lvl in stack.all_levels()]) @ mask  # (Σk, nv)
        row_space = np.linalg.pinv(jac) @ jac
        qdot = result.velocities[k]
        assert np.linalg.norm(qdot - row_space @ qdot) <= 1e-8 * np.linalg.norm(qdot)
        other = rng.normal(size=qdot.size)
        assert np.linalg.norm(other - row_space @ other) > 0.5 * np.linalg.norm(other)


def test_lower_priority_conflicting_task_does_not_disturb_a_higher_one(pool: TaskPool) -> None:
    """Adding, below the right-hand position task, a screw task that wants the same hand elsewhere leaves the
    higher task's error trajectory unchanged (and the lower task does not reach its target)."""
    high = [("right_grab", 2.0, {"translation": [0.15, 0.0, 0.1]}), ("com", 2.0, None), ("two_feet", 2.0, None)]
    alone = _stack(pool, high).simulate(pool.robot.q_reference, 1.0, RATE_HZ)
    conflicting = high + [("right_screw", 3.0, {"translation": [-0.1, -0.1, -0.1], "rpy": [0.3, 0.0, 0.0]})]
    both = _stack(pool, conflicting).simulate(pool.robot.q_reference, 1.0, RATE_HZ)
    for name in ("right_grab", "com", "two_feet"):
        np.testing.assert_allclose(both.task_errors[name], alone.task_errors[name], atol=5e-4, err_msg=name)
    assert not np.allclose(both.configurations, alone.configurations, atol=1e-3)  # the low task did act
    screw_error = np.linalg.norm(both.task_errors["right_screw"], axis=1)
    assert screw_error[-1] > 0.1  # ... but could not reach its conflicting target


def test_joint_limit_violations_are_reported(pool: TaskPool) -> None:
    """Pulling the right hand across the body drives the shoulder past its limit: reported once per joint."""
    stack = _stack(pool, [("right_grab", 3.0, {"translation": [0.1, 0.45, 0.0]})])
    result = stack.simulate(pool.robot.q_reference, 1.0, RATE_HZ)
    assert result.limit_violations
    names = [v[1] for v in result.limit_violations]
    assert len(names) == len(set(names))
    for t, name, value, lower, upper in result.limit_violations:
        assert name.startswith(("arm_right", "torso")) and not lower <= value <= upper
        assert 0.0 < t <= 1.0


def test_damped_pinv_is_the_pseudo_inverse_for_full_rank_matrices() -> None:
    """With negligible damping the damped inverse equals the Moore-Penrose pseudo-inverse."""
    matrix = np.random.default_rng(1).normal(size=(4, 9))
    np.testing.assert_allclose(damped_pinv(matrix, 1e-9), np.linalg.pinv(matrix), atol=1e-9)


def test_posture_level_takes_only_the_freedom_the_tasks_leave(pool: TaskPool) -> None:
    """Below the tasks, a posture level leaves every task's reference behaviour exact (strict hierarchy) while it
    changes the joint motion, pulling the free joints toward its reference posture."""
    from task_recognition.tasks.posture_task import PostureTask

    plain = _stack(pool, FEASIBLE)
    alone = plain.simulate(pool.robot.q_reference, 1.0, RATE_HZ)
    posture = PostureTask("posture", pool.robot)
    reference = posture.current_value(Configuration(pool.robot, pool.robot.q_reference))
    reference[list(posture.q_indices).index(pool.robot.joint_q_indices(["arm_left_4_joint"])[0])] -= 0.3
    posture.set_target(reference)  # a reference posture with the (task-free) left elbow bent further
    regularised = StackOfTasks(pool.robot, plain.levels, pool.support, posture=StackLevel(posture, 2.0))
    with_posture = regularised.simulate(pool.robot.q_reference, 1.0, RATE_HZ)
    data = pool.robot.model.createData()
    for k in range(0, len(with_posture.times_s), 10):  # every task level still follows ė* = −λ e exactly (eq. 1)
        conf = Configuration(pool.robot, with_posture.configurations[k], data)
        for level in plain.all_levels():
            achieved = level.task.compute_jacobian(conf) @ with_posture.velocities[k]
            np.testing.assert_allclose(achieved, -level.gain * level.task.compute_error(conf), atol=1e-7)
    elbow = pool.robot.joint_q_indices(["arm_left_4_joint"])[0]
    bent = lambda r: pool.robot.q_reference[elbow] - r.configurations[-1, elbow]  # noqa: E731
    assert abs(bent(alone)) < 0.05 and bent(with_posture) > 0.15


@pytest.mark.parametrize("mode", [JointLimitMode.CLAMP, JointLimitMode.LOCK])
def test_joint_limits_keep_the_motion_within_bounds(pool: TaskPool, mode: JointLimitMode) -> None:
    """The reach that drives the shoulder past its limit (above) stays within every bound when the stack clamps
    or locks the bounded joints; a joint rests exactly on its bound."""
    model = pool.robot.model
    stack = _stack(pool, [("right_grab", 3.0, {"translation": [0.1, 0.45, 0.0]})])
    stack.joint_limits = mode
    result = stack.simulate(pool.robot.q_reference, 1.0, RATE_HZ)
    q = result.configurations[:, 7:]
    lo, hi = model.lowerPositionLimit[7:], model.upperPositionLimit[7:]
    assert result.limit_violations == [] and result.limited_samples > 10
    assert np.all(q >= lo - 1e-9) and np.all(q <= hi + 1e-9)
    on_bound = np.isclose(q[-1], lo, atol=1e-9) | np.isclose(q[-1], hi, atol=1e-9)
    assert on_bound[pool.robot.controlled_mask[6:] > 0].any()
    # locking keeps the reach exact at velocity level (the other joints take over the locked one's share);
    # clamping after the solve does not
    reach = stack.levels[0]
    residual = []
    for k in range(result.times_s.size):
        conf = Configuration(pool.robot, result.configurations[k])
        achieved = reach.task.compute_jacobian(conf) @ result.velocities[k]
        residual.append(np.abs(achieved + reach.gain * reach.task.compute_error(conf)).max())
    assert (max(residual) < 1e-7) == (mode is JointLimitMode.LOCK)
