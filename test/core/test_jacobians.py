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
