"""The stack of tasks: recursive task-priority control law, eq. (3), and its integration.

    q̇_0 = 0,  P^A_0 = I
    q̇_i = q̇_{i-1} + (J_i P^A_{i-1})⁺ (ė*_i − J_i q̇_{i-1})          (3)
    P^A_i = P^A_{i-1} − (J_i P^A_{i-1})⁺ (J_i P^A_{i-1})             (4)

with ė*_i = −λ_i e_i (eq. 1) and damped pseudo-inverses. The support constraint (left sole fixed) is the first
level; locked joints (grippers) are removed by starting from P^A_0 = diag(controlled joints). The velocity of every level lies in the row space of the stacked Jacobians — the property the
recognizer relies on.

What real stacks of tasks add, each off by default (the default motion is unchanged to the bit):

* a lowest-priority *posture* level (:class:`~task_recognition.tasks.posture_task.PostureTask` toward a
  reference posture), the regularisation that takes whatever freedom the tasks leave;
* joint limits as SoT implementations handle them (:class:`JointLimitMode`): ``CLAMP`` saturates each joint's
  velocity after the solve so that the next sample stays within its bounds (sot-core's JointLimitator: the
  tasks are then no longer exactly followed); ``LOCK`` removes a joint that would cross a bound from the control,
  P^A_0 without its column, and drives it onto the bound (q̇_0 = (bound − q)/dt for that joint), so that the
  other joints take over its share of the tasks; a locked joint is released as soon as the solve would move
  it back inside;
* a control rate different from the published rate (see :func:`sot_sim.scenarios.simulate_scenario`).
"""

from __future__ import annotations

import enum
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
POSTURE_CUTOFF = 1e-6  # the same for the posture level: J_p P^A has singular values ~1 or round-off left by
# the damped levels above (measured up to ~2e-10), which the posture's full-rank J_p would amplify into motion


def damped_pinv(matrix: np.ndarray, damping: float, cutoff: float = SINGULAR_CUTOFF) -> np.ndarray:
    """Damped least-squares inverse V diag(σ/(σ² + μ²)) Uᵀ of a (k, n) matrix.

    Singular values below ``cutoff · max(σ_max, 1)`` are dropped: in a conflict, J_i P^A keeps
    round-off singular values that damping alone would amplify into motion disturbing the higher levels.
    """
    u, s, vt = np.linalg.svd(matrix, full_matrices=False)
    keep = s > cutoff * max(s.max(initial=0.0), 1.0)
    return (vt.T * np.where(keep, s / (s**2 + damping**2), 0.0)) @ u.T


class JointLimitMode(enum.Enum):
    """How the stack treats the URDF's joint position limits."""

    NONE = "none"  # not enforced; violations are reported
    CLAMP = "clamp"  # velocities saturated after the solve (sot-core JointLimitator)
    LOCK = "lock"  # joints at a bound removed from the control (active set), driven onto the bound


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
    limited_samples: int = 0  # samples at which a joint limit changed the velocity (CLAMP / LOCK)


class StackOfTasks:
    """An ordered stack of tasks (highest priority first), below an optional support constraint and above an
    optional posture level, with optional joint-limit handling."""

    def __init__(
        self,
        robot: RobotModel,
        levels: list[StackLevel],
        support: Task | None = None,
        damping: float = DEFAULT_DAMPING,
        posture: StackLevel | None = None,
        joint_limits: JointLimitMode = JointLimitMode.NONE,
    ) -> None:
        self.robot = robot
        self.levels = list(levels)
        self.support = support
        self.damping = damping
        self.posture = posture
        self.joint_limits = joint_limits
        model = robot.model
        first = 2 if robot.free_flyer else 1
        self._limit_v = np.array([model.joints[j].idx_v for j in range(first, model.njoints)], dtype=int)
        self._limit_q = np.array([model.joints[j].idx_q for j in range(first, model.njoints)], dtype=int)
        for level in self.levels + ([posture] if posture is not None else []):
            if not level.gain > 0.0:
                msg = f"task {level.task.name}: gain must be > 0, got {level.gain}"
                raise SolverError(msg)

    def all_levels(self) -> list[StackLevel]:
        """The support (if any) followed by the task levels, in priority order."""
        head = [StackLevel(self.support, SUPPORT_GAIN)] if self.support is not None else []
        tail = [self.posture] if self.posture is not None else []
        return head + self.levels + tail

    def velocity(self, conf: Configuration, free: np.ndarray | None = None, qdot0: np.ndarray | None = None) -> np.ndarray:
        """q̇ from eq. (3) at ``conf`` (nv,), from q̇_0 = ``qdot0`` (default 0) and P^A_0 = diag(``free``)
        (default: the controlled joints; locked joints never move)."""
        nv = self.robot.nv
        qdot = np.zeros(nv) if qdot0 is None else np.array(qdot0, dtype=float)
        projector = np.diag(self.robot.controlled_mask if free is None else free)  # P^A_0
        for level in self.all_levels():
            jac = level.task.compute_jacobian(conf)
            reference = -level.gain * level.task.compute_error(conf)  # ė* (1)
            jp = jac @ projector
            jp_pinv = damped_pinv(jp, self.damping, POSTURE_CUTOFF if level is self.posture else SINGULAR_CUTOFF)
            qdot = qdot + jp_pinv @ (reference - jac @ qdot)
            projector = projector - jp_pinv @ jp
        return qdot

    def limited_velocity(self, conf: Configuration, dt: float) -> tuple[np.ndarray, bool]:
        """q̇ at ``conf`` with the joint limits handled as ``joint_limits`` says, and whether they acted."""
        qdot = self.velocity(conf)
        if self.joint_limits is JointLimitMode.NONE:
            return qdot, False
        model = self.robot.model
        q = conf.q[self._limit_q]
        lower = (model.lowerPositionLimit[self._limit_q] - q) / dt  # velocities reaching each bound in one step
        upper = (model.upperPositionLimit[self._limit_q] - q) / dt
        controlled = self.robot.controlled_mask[self._limit_v] > 0.0
        if self.joint_limits is JointLimitMode.CLAMP:
            v = qdot[self._limit_v]
            clamped = np.where(controlled, np.clip(v, lower, upper), v)
            qdot[self._limit_v] = clamped
            return qdot, bool(np.any(clamped != v))
        free = self.robot.controlled_mask.copy()
        qdot0 = np.zeros(self.robot.nv)
        acted = False
        for _ in range(self._limit_v.size):  # active set: lock every joint the solve would push across a bound
            v = qdot[self._limit_v]
            crossing = controlled & (free[self._limit_v] > 0.0) & ((v < lower) | (v > upper))
            if not crossing.any():
                break
            acted = True
            idx = self._limit_v[crossing]
            free[idx] = 0.0
            qdot0[idx] = np.where(v[crossing] < lower[crossing], lower[crossing], upper[crossing])
            qdot = self.velocity(conf, free, qdot0)
        return qdot, acted

    def simulate(self, q0: np.ndarray, duration_s: float, rate_hz: float) -> SimulationResult:
        """Integrate q̇ on the configuration manifold (``pin.integrate``) at ``rate_hz`` for ``duration_s``.

        Joint limits are handled as ``joint_limits`` says; each joint that leaves its limits is reported once.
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
        limited = 0
        for k in range(steps):
            conf = Configuration(self.robot, q, data)
            for level in self.all_levels():
                errors[level.task.name][k] = level.task.compute_error(conf)
            qdot, acted = self.limited_velocity(conf, dt)
            limited += acted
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
            limited_samples=limited,
        )
