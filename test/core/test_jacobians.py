"""Every task Jacobian of the pool (and the support) matches finite differences taken with pin.integrate.

The stack of tasks, the recognizer and the mocap IK all consume ``Task.compute_jacobian``, so this one test
guards all three.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from task_recognition.configuration import Configuration
from task_recognition.tasks import GazeTarget, GazeTask


def random_configuration(robot, rng: np.random.Generator) -> np.ndarray:
    """A configuration near half-sitting: random base placement, joints moved within their limits."""
    model = robot.model
    q = robot.q_reference.copy()
    q[:3] += rng.uniform(-0.2, 0.2, 3)
    q[3:7] = pin.Quaternion(pin.rpy.rpyToMatrix(*rng.uniform(-0.3, 0.3, 3))).coeffs()
    lo, hi = model.lowerPositionLimit[7:], model.upperPositionLimit[7:]
    q[7:] = np.clip(q[7:] + rng.uniform(-0.3, 0.3, model.nq - 7), lo, hi)
    return q


def motionless_samples(robot, rng: np.random.Generator, count: int):
    """A :class:`Motion` of ``count`` random configurations (zero velocities): kinematics at unrelated samples."""
    from task_recognition.motion import Motion

    configurations = np.array([random_configuration(robot, rng) for _ in range(count)])
    zeros = np.zeros(robot.nv)
    return Motion(np.arange(count) * 0.01, np.full(count, 0.01), configurations, np.zeros((count, robot.nv)), zeros,
                  np.zeros((robot.nv, robot.nv)), False)


def numerical_jacobian(task, robot, q: np.ndarray, step: float = 1e-6) -> np.ndarray:
    """Central differences of e(q ⊕ δ) over the tangent space."""
    jac = np.zeros((task.dim, robot.nv))
    for k in range(robot.nv):
        dv = np.zeros(robot.nv)
        dv[k] = step
        e_plus = task.compute_error(Configuration(robot, pin.integrate(robot.model, q, dv)))
        e_minus = task.compute_error(Configuration(robot, pin.integrate(robot.model, q, -dv)))
        jac[:, k] = (e_plus - e_minus) / (2 * step)
    return jac


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_every_task_jacobian_matches_finite_differences(pool, seed):
    rng = np.random.default_rng(seed)
    robot = pool.robot
    q = random_configuration(robot, rng)
    conf = Configuration(robot, q)
    for task in [pool.support, *pool.tasks]:
        # targets away from the current value so that Jlog terms are not the identity
        if isinstance(task, GazeTask):
            camera = conf.frame_placement(task.frame_id)
            task.set_target(GazeTarget(camera.act(np.array([0.2, -0.1, 1.5])), np.array([0.05, -0.02])))
        else:
            value = task.current_value(conf)
            task.set_target(task.retract(value, rng.uniform(-0.3, 0.3, task.dim)))
        analytic = task.compute_jacobian(conf)
        numeric = numerical_jacobian(task, robot, q)
        assert analytic.shape == (task.dim, robot.nv)
        np.testing.assert_allclose(analytic, numeric, atol=1e-6, err_msg=f"task {task.name}")


def test_recognizer_batched_gaze_jacobian_matches_finite_differences(pool):
    """``PoolKinematics.gaze_jacobian`` (T, 2, nv), built from the camera placements and Jacobians of every
    sample for a gazed point the recognizer estimates, is ∂s/∂q of the image point at each sample (locked
    joints zeroed); for several points at once (the gazed-point fit's batches), each point's, bit for bit."""
    from task_recognition.reverse_control.kinematics import pool_kinematics

    robot = pool.robot
    motion = motionless_samples(robot, np.random.default_rng(3), 4)
    configurations, n = motion.configurations, motion.n_samples
    gaze = next(task for task in pool.tasks if isinstance(task, GazeTask))
    kin = pool_kinematics(motion, pool)
    camera = Configuration(robot, configurations[0]).frame_placement(gaze.frame_id)
    point = camera.act(np.array([0.1, 0.15, 1.2]))
    batched = kin.gaze_jacobian(gaze.name, point)
    assert batched.shape == (n, 2, robot.nv)
    gaze.set_target(GazeTarget(point, np.zeros(2)))
    for k, q in enumerate(configurations):
        numeric = numerical_jacobian(gaze, robot, q) * robot.controlled_mask
        np.testing.assert_allclose(batched[k], numeric, atol=1e-6, err_msg=f"sample {k}")
    points = point + np.array([[0.0, 0.0, 0.0], [0.3, -0.2, 0.1], [-0.1, 0.4, 2.0]])
    for each, alone in zip(kin.gaze_jacobian(gaze.name, points), [kin.gaze_jacobian(gaze.name, p) for p in points]):
        assert np.array_equal(each, alone)


def test_ik_residual_jacobian_through_dintegrate_matches_finite_differences(pool):
    """The mocap IK's residual Jacobian J(q) · dIntegrate/dv at q = integrate(q₀, x), x ≠ 0, is the derivative
    of its weighted residuals with respect to the tangent displacement x (central differences in x)."""
    from task_recognition.config import config_file
    from task_recognition.mocap_ik import MocapIK, load_tracked_bodies
    from task_recognition.mocap_ik_problem import FrameProblem

    rng = np.random.default_rng(4)
    robot = pool.robot
    ik = MocapIK(robot, load_tracked_bodies(config_file("mocap.yaml"), robot))
    measured = Configuration(robot, random_configuration(robot, rng))
    for task in ik.tasks:
        task.set_target(measured.frame_placement(task.frame_id))
    q0 = random_configuration(robot, rng)
    problem = FrameProblem(ik, q0, ik.tasks, ik.columns)
    x = rng.uniform(-0.2, 0.2, ik.columns.size)  # away from q₀: dIntegrate is not the identity there
    analytic = problem.jacobian(x)
    step = 1e-6
    numeric = np.zeros_like(analytic)
    for j in range(x.size):
        dx = np.zeros_like(x)
        dx[j] = step
        numeric[:, j] = (problem.residual(x + dx) - problem.residual(x - dx)) / (2 * step)
    assert analytic.shape == (6 * len(ik.tasks), ik.columns.size)
    np.testing.assert_allclose(analytic, numeric, atol=1e-6)


def test_pool_kinematics_stacked_jacobians_equal_each_tasks_own_jacobian(pool):
    """``pool_kinematics`` builds every task's Jacobian for all samples at once from one pinocchio pass per
    sample (:func:`frame_samples` + :func:`stacked_jacobian`): at every sample it equals the task's own
    ``compute_jacobian`` with the target held at the first sample (locked joints zeroed), support included."""
    import copy

    from task_recognition.reverse_control.kinematics import pool_kinematics

    robot = pool.robot
    motion = motionless_samples(robot, np.random.default_rng(5), 5)
    configurations, n = motion.configurations, motion.n_samples
    kin = pool_kinematics(motion, pool)
    first = Configuration(robot, configurations[0])
    for task in [pool.support, *pool.tasks]:
        if isinstance(task, GazeTask):
            continue  # its Jacobian depends on the gazed point: test_recognizer_batched_gaze_jacobian_...
        own = copy.copy(task)
        own.hold(first)
        stacked = kin.support if task is pool.support else kin.jacobians[task.name]
        assert stacked.shape == (n, task.dim, robot.nv)
        for k, q in enumerate(configurations):
            expected = own.compute_jacobian(Configuration(robot, q)) * robot.controlled_mask
            np.testing.assert_allclose(stacked[k], expected, rtol=1e-12, atol=1e-12, err_msg=f"{task.name} sample {k}")

