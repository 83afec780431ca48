"""The stack of tasks: recursive task-priority control law, eq. (3), and its integration.

    q̇_0 = 0,  P^A_0 = I
    q̇_i = q̇_{i-1} + (J_i P^A_{i-1})⁺ (ė*_i − J_i q̇_{i-1})          (3)
    P^A_i = P^A_{i-1} − (J_i P^A_{i-1})⁺ (J_i P^A_{i-1})             (4)

with ė*_i = −λ_i e_i (eq. 1) and damped pseudo-inverses. The support constraint (left sole fixed) is the first
level; locked joints (grippers) are removed by starting from P^A_0 = diag(controlled joints). The velocity of every level lies in the row space of the stacked Jacobians — the property the
recognizer relies on.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from .configuration import Configuration
from .errors import SolverError
from .robot import RobotModel
from .tasks import Task

DEFAULT_DAMPING = 1e-6
SUPPORT_GAIN = 10.0  # [1/s] the support task holds its initial placement; its error stays ~0


SINGULAR_CUTOFF = 1e-10  # relative singular value below which a direction is treated as lost (conflict)


def damped_pinv(matrix: np.ndarray, damping: float) -> np.ndarray:
    """Damped least-squares inverse V diag(σ/(σ² + μ²)) Uᵀ of a (k, n) matrix.

    Singular values below ``SINGULAR_CUTOFF · max(σ_max, 1)`` are dropped: in a conflict, J_i P^A keeps
    round-off singular values that damping alone would amplify into motion disturbing the higher levels.
    """
    u, s, vt = np.linalg.svd(matrix, full_matrices=False)
    keep = s > SINGULAR_CUTOFF * max(s.max(initial=0.0), 1.0)
    return (vt.T * np.where(keep, s / (s**2 + damping**2), 0.0)) @ u.T


@dataclass
class StackLevel:
    """One level of the stack: a task and its exponential-decrease gain λ [1/s] (eq. 1)."""

    task: Task
    gain: float


@dataclass
class SimulationResult:
    """Sampled motion of a stack of tasks.

    ``velocities[t]`` is the velocity applied from ``times_s[t]`` to ``times_s[t+1]``, so that
    ``configurations[t+1] = integrate(configurations[t], velocities[t] · dt)`` exactly.
    """

    times_s: np.ndarray  # (T,)
    configurations: np.ndarray  # (T, nq)
    velocities: np.ndarray  # (T, nv)  [rad/s, m/s]
    task_errors: dict[str, np.ndarray]  # name -> (T, k)
    limit_violations: list[tuple[float, str, float, float, float]] = field(default_factory=list)
    # (time [s], joint, value, lower, upper) of each joint out of its limits, first occurrence per joint


class StackOfTasks:
    """An ordered stack of tasks (highest priority first), below an optional support constraint."""

    def __init__(
        self, robot: RobotModel, levels: list[StackLevel], support: Task | None = None, damping: float = DEFAULT_DAMPING
    ) -> None:
        self.robot = robot
        self.levels = list(levels)
        self.support = support
        self.damping = damping
        for level in self.levels:
            if not level.gain > 0.0:
                msg = f"task {level.task.name}: gain must be > 0, got {level.gain}"
                raise SolverError(msg)

    def all_levels(self) -> list[StackLevel]:
        """The support (if any) followed by the task levels, in priority order."""
        head = [StackLevel(self.support, SUPPORT_GAIN)] if self.support is not None else []
        return head + self.levels

    def velocity(self, conf: Configuration) -> np.ndarray:
        """q̇ from eq. (3) at ``conf`` (nv,)."""
        nv = self.robot.nv
        qdot = np.zeros(nv)
        projector = np.diag(self.robot.controlled_mask)  # P^A_0: locked joints never move
        for level in self.all_levels():
            jac = level.task.compute_jacobian(conf)
            reference = -level.gain * level.task.compute_error(conf)  # ė* (1)
            jp = jac @ projector
            jp_pinv = damped_pinv(jp, self.damping)
            qdot = qdot + jp_pinv @ (reference - jac @ qdot)
            projector = projector - jp_pinv @ jp
        return qdot

    def simulate(self, q0: np.ndarray, duration_s: float, rate_hz: float) -> SimulationResult:
        """Integrate q̇ on the configuration manifold (``pin.integrate``) at ``rate_hz`` for ``duration_s``.

        Joint limits are not enforced; each joint that leaves its limits is reported once.
        """
        dt = 1.0 / rate_hz
        steps = int(round(duration_s * rate_hz)) + 1
        data = self.robot.model.createData()
        q = np.array(q0, dtype=float)
        configurations = np.zeros((steps, self.robot.nq))
        velocities = np.zeros((steps, self.robot.nv))
        errors = {lvl.task.name: np.zeros((steps, lvl.task.dim)) for lvl in self.all_levels()}
        violations: list[tuple[float, str, float, float, float]] = []
        seen: set[str] = set()
        for k in range(steps):
            conf = Configuration(self.robot, q, data)
            for level in self.all_levels():
                errors[level.task.name][k] = level.task.compute_error(conf)
            qdot = self.velocity(conf)
            if not np.all(np.isfinite(qdot)):
                msg = f"stack of tasks diverged at t={k * dt:.3f} s (non-finite velocity)"
                raise SolverError(msg)
            configurations[k], velocities[k] = q, qdot
            for name, value, lo, hi in self.robot.joint_limit_violations(q):
                if name not in seen:
                    seen.add(name)
                    violations.append((k * dt, name, value, lo, hi))
            q = pin.integrate(self.robot.model, q, qdot * dt)
        return SimulationResult(
            times_s=np.arange(steps) * dt,
            configurations=configurations,
            velocities=velocities,
            task_errors=errors,
            limit_violations=violations,
        )
