"""Motions of the pool's tasks made by another controller: pink's weighted QP differential IK.

Not a stack of tasks: every task is a weighted term of one quadratic program (pink 4.4, solved by quadprog)

    min_Δq  Σ_i c_i ‖J_i Δq + α_i e_i‖²  +  c_p ‖Δq_joints + α_p (q ⊖ q_start)‖²  +  δ ‖Δq‖²
    s.t.    J_s Δq = −α_s e_s                      (support: the left sole stays where it is)
            q_min ≤ q ⊕ Δq ≤ q_max,  |Δq| ≤ v_max dt  (optional ConfigurationLimit, VelocityLimit)

at a control rate of 200 Hz, with v = Δq / dt. The tasks are the pool's own task functions (error and Jacobian
of :mod:`task_recognition.tasks`), so that truth and recognition speak of the same tasks; pink's gain α_i is
λ_i dt, so that an unconstrained, uncontested task decreases as ė = −λ_i e (eq. 1) — the behaviour the
recognizer fits — while a contested one (weights, posture, limits) does not. The optional low-cost
``PostureTask`` toward the start posture is the regularisation every real whole-body controller carries; it is
not part of the truth.

A task's reference is either its target (exponential behaviour) or a minimum-jerk trajectory from its value at
its start to the target over ``min_jerk_s`` (the error reference e*(t) = (1 − σ(τ)) e(start), σ(τ) = 10τ³ −
15τ⁴ + 6τ⁵). A task may enter the stack at ``start_s`` and leave it at ``stop_s`` (stack switches); its target
is resolved against the configuration at its start.

Random motions and their truth (the identifiable task set) are in :mod:`sot_sim.pink_random`.
"""

from __future__ import annotations

import contextlib
import logging
import warnings
from dataclasses import dataclass, replace

import numpy as np
import pinocchio as pin

from task_recognition.configuration import Configuration
from task_recognition.errors import ConfigError, SolverError
from task_recognition.pool import TaskPool
from task_recognition.stack import SUPPORT_GAIN
from task_recognition.tasks import Task
from task_recognition.trajectory import JointTrajectory

from .scenarios import DEFAULT_RATE_HZ, TaskSpec, resolve_target

with warnings.catch_warnings():  # qpsolvers warns about solvers it does not find
    warnings.simplefilter("ignore")
    import pink
    from pink.limits import ConfigurationLimit, VelocityLimit
    from pink.tasks import PostureTask
    from pink.tasks import Task as PinkTask

PINK_SOLVER = "quadprog"
PINK_DAMPING = 1e-8  # Tikhonov weight δ of the QP (quadprog needs a positive-definite Hessian)
DEFAULT_POSTURE_GAIN = 1.0  # [1/s] posture task's λ (its pull is set by its cost)
LIMIT_TOLERANCE_RAD = 1e-3  # a joint closer than this to a bound is "at" it
VELOCITY_SATURATION = 0.99  # |v| above this share of the bound is "at" the velocity limit


@dataclass(frozen=True)
class PinkTaskSpec:
    """One weighted task of a pink motion: a scenario level (task, gain λ [1/s], target), its QP weight, when it
    is in the stack [s] and whether it follows a minimum-jerk reference of ``min_jerk_s`` seconds."""

    spec: TaskSpec
    cost: float = 1.0
    start_s: float = 0.0
    stop_s: float | None = None
    min_jerk_s: float | None = None

    @property
    def name(self) -> str:
        return self.spec.task

    def active(self, t: float, dt: float) -> bool:
        eps = 1e-6 * dt
        return t >= self.start_s - eps and (self.stop_s is None or t < self.stop_s - eps)


@dataclass(frozen=True)
class PinkMotion:
    """What pink is asked to do: the tasks, the optional posture task and limits, duration and control rate."""

    tasks: tuple[PinkTaskSpec, ...]
    duration_s: float
    rate_hz: float = DEFAULT_RATE_HZ
    posture_cost: float | None = None  # None: no PostureTask
    posture_gain: float = DEFAULT_POSTURE_GAIN  # [1/s]
    configuration_limit: bool = False
    velocity_limit_scale: float | None = None  # None: no VelocityLimit; else share of the URDF's velocity limits
    name: str = "pink"

    @property
    def task_names(self) -> list[str]:
        return [t.name for t in self.tasks]

    @property
    def switch_times_s(self) -> list[float]:
        """Times [s] at which the set of active tasks changes (after the start)."""
        times = {t.start_s for t in self.tasks if t.start_s > 0.0} | {t.stop_s for t in self.tasks if t.stop_s is not None}
        return sorted(times)

    def without(self, name: str) -> "PinkMotion":
        return replace(self, tasks=tuple(t for t in self.tasks if t.name != name))


@dataclass(frozen=True)
class ResolvedTarget:
    """A task's target resolved at its start (list form of ``Task.target_to_list``) and, for a minimum-jerk
    reference, its initial error e(start)."""

    target: list[float]
    initial_error: list[float] | None = None


@dataclass
class PinkRun:
    """A simulated pink motion (sampled at the control rate)."""

    motion: PinkMotion
    times_s: np.ndarray  # (T,)
    configurations: np.ndarray  # (T, nq)
    velocities: np.ndarray  # (T, nv) applied from times_s[t] to times_s[t+1]
    task_errors: dict[str, np.ndarray]  # name -> (T, k), NaN while the task is not in the stack
    resolved: dict[str, ResolvedTarget]
    limit_samples: int = 0  # samples at which a position or velocity bound is active

    def trajectory(self, robot_actuated_joints: list[str], root_nq: int = 7) -> JointTrajectory:
        """The motion as a :class:`JointTrajectory` (actuated joints in model order, base placement)."""
        q = self.configurations
        base = q[:, :7].copy() if root_nq == 7 else None
        return JointTrajectory(self.times_s.copy(), list(robot_actuated_joints), q[:, root_nq:].copy(), base,
                               source=self.motion.name)

    def converged(self, convergence: float, floor: float = 1e-4) -> bool:
        """Every moving task's final error is below ``convergence`` times its error when it entered the stack
        (tasks that leave the stack are not judged)."""
        for spec in self.motion.tasks:
            if spec.spec.hold or spec.stop_s is not None:
                continue
            errors = self.task_errors[spec.name]
            norms = np.linalg.norm(errors[np.all(np.isfinite(errors), axis=1)], axis=1)
            if norms.size == 0 or norms[-1] > max(convergence * norms[0], floor):
                return False
        return True


class PoolTask(PinkTask):
    """A pool task (:class:`task_recognition.tasks.Task`) as a pink task: the same error and Jacobian.

    pink's first-order dynamics J Δq = −α e with α = λ dt is ė = −λ e at velocity level (eq. 1). A
    minimum-jerk reference moves the target: ``set_reference`` sets it for the current time.
    """

    def __init__(self, task: Task, kinematics: "_Kinematics", cost: float, gain: float) -> None:
        super().__init__(cost=float(cost), gain=float(gain))
        self.task = task
        self.kinematics = kinematics

    def compute_error(self, configuration: pink.Configuration) -> np.ndarray:
        return self.task.compute_error(self.kinematics(configuration.q))

    def compute_jacobian(self, configuration: pink.Configuration) -> np.ndarray:
        return self.task.compute_jacobian(self.kinematics(configuration.q))

    def __repr__(self) -> str:
        return f"PoolTask({self.task.name!r}, cost={self.cost}, gain={self.gain})"


class _Kinematics:
    """One :class:`Configuration` per configuration vector, shared by every pool task of a control step."""

    def __init__(self, pool: TaskPool) -> None:
        self.robot = pool.robot
        self.data = pool.robot.model.createData()
        self._q: np.ndarray | None = None
        self._conf: Configuration | None = None

    def __call__(self, q: np.ndarray) -> Configuration:
        if self._q is None or not np.array_equal(self._q, q):
            self._q = np.array(q)
            self._conf = Configuration(self.robot, self._q, self.data)
        return self._conf


def min_jerk(tau: float) -> float:
    """σ(τ) = 10τ³ − 15τ⁴ + 6τ⁵ for τ clipped to [0, 1]: 0 → 1 with zero velocity and acceleration at both ends."""
    tau = min(max(tau, 0.0), 1.0)
    return tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)


def _set_reference(task: Task, spec: PinkTaskSpec, resolved: ResolvedTarget, t: float) -> None:
    final = task.target_from_list(resolved.target)
    if resolved.initial_error is None:
        task.set_target(final)
        return
    remaining = 1.0 - min_jerk((t - spec.start_s) / spec.min_jerk_s)
    task.set_target(task.retract(final, remaining * np.asarray(resolved.initial_error)))


def _resolve(task: Task, spec: PinkTaskSpec, conf: Configuration) -> ResolvedTarget:
    target = resolve_target(spec.spec, task, conf)
    task.set_target(target)
    initial = None
    if spec.min_jerk_s is not None and not spec.spec.hold:
        initial = [float(x) for x in task.compute_error(conf)]
    return ResolvedTarget(task.target_to_list(target), initial)


def _limits(model: pin.Model, motion: PinkMotion) -> list:
    limits: list = []
    if motion.configuration_limit:
        limits.append(ConfigurationLimit(model))
    if motion.velocity_limit_scale is not None:
        limits.append(VelocityLimit(model, np.asarray(model.velocityLimit) * motion.velocity_limit_scale))
    return limits


def _at_limit(robot, q: np.ndarray, v: np.ndarray, motion: PinkMotion) -> bool:
    model = robot.model
    root_nq, root_nv = robot.root_nq, (6 if robot.free_flyer else 0)
    controlled = robot.controlled_mask[root_nv:] > 0
    if motion.configuration_limit:
        lo, hi = model.lowerPositionLimit[root_nq:], model.upperPositionLimit[root_nq:]
        qa = q[root_nq:]
        if np.any(controlled & ((qa - lo < LIMIT_TOLERANCE_RAD) | (hi - qa < LIMIT_TOLERANCE_RAD))):
            return True
    if motion.velocity_limit_scale is not None:
        vmax = np.asarray(model.velocityLimit[root_nv:]) * motion.velocity_limit_scale
        if np.any(controlled & (np.abs(v[root_nv:]) >= VELOCITY_SATURATION * vmax)):
            return True
    return False


@contextlib.contextmanager
def _quiet_pink():
    """pink logs a warning per step for a configuration out of its limits (re-simulations may leave them)."""
    previous = logging.root.manager.disable
    logging.disable(logging.WARNING)
    try:
        yield
    finally:
        logging.disable(previous)


def simulate_pink(
    motion: PinkMotion,
    pool: TaskPool,
    q0: np.ndarray | None = None,
    resolved: dict[str, ResolvedTarget] | None = None,
    check_limits: bool = True,
) -> PinkRun:
    """Run pink on ``motion`` from ``q0`` (default: the robot's reference posture) at ``motion.rate_hz``.

    Targets are resolved at each task's start unless ``resolved`` gives them (re-simulations keep the
    original's). Raises :class:`SolverError` if the QP has no solution or, with ``check_limits``, if the motion
    leaves the joint limits (possible only without ConfigurationLimit).
    """
    with _quiet_pink():
        return _simulate_pink(motion, pool, q0, resolved, check_limits)


def _check(motion: PinkMotion) -> None:
    dt = 1.0 / motion.rate_hz
    for spec in motion.tasks:
        if not 0.0 < spec.spec.gain * dt <= 1.0:
            msg = f"{motion.name} task {spec.name!r}: gain {spec.spec.gain} 1/s is not in (0, {motion.rate_hz:g}] at {motion.rate_hz:g} Hz"
            raise ConfigError(msg)
        if spec.min_jerk_s is not None and not spec.min_jerk_s > 0.0:
            msg = f"{motion.name} task {spec.name!r}: min_jerk_s must be > 0, got {spec.min_jerk_s}"
            raise ConfigError(msg)


class _Controller:
    """pink's QP for ``motion`` at one control step: the active tasks' references, the solve, its checks."""

    def __init__(self, motion: PinkMotion, pool: TaskPool, q0: np.ndarray, resolved: dict[str, ResolvedTarget]) -> None:
        self.motion, self.pool, self.resolved = motion, pool, resolved
        self.dt = 1.0 / motion.rate_hz
        self.kinematics = _Kinematics(pool)
        pool.support.hold(self.kinematics(q0))
        self.support = PoolTask(pool.support, self.kinematics, 1.0, SUPPORT_GAIN * self.dt)
        self.adapters = {s.name: PoolTask(pool[s.name], self.kinematics, s.cost, s.spec.gain * self.dt) for s in motion.tasks}
        self.posture = None
        if motion.posture_cost is not None:
            self.posture = PostureTask(cost=float(motion.posture_cost), gain=motion.posture_gain * self.dt)
            self.posture.set_target(q0)
        self.limits = _limits(pool.robot.model, motion)
        self.data = pool.robot.model.createData()

    def references(self, q: np.ndarray, t: float) -> dict[str, np.ndarray]:
        """Set the reference of every task active at ``t`` (resolving targets at a task's start); their errors."""
        conf = self.kinematics(q)
        errors = {}
        for spec in self.motion.tasks:
            if spec.active(t, self.dt):
                task = self.pool[spec.name]
                if spec.name not in self.resolved:
                    self.resolved[spec.name] = _resolve(task, spec, conf)
                _set_reference(task, spec, self.resolved[spec.name], t)
                errors[spec.name] = task.compute_error(conf)
        return errors

    def velocity(self, q: np.ndarray, active: list[str], t: float) -> np.ndarray:
        """pink's velocity for the tasks ``active`` at ``q`` (references already set)."""
        tasks = [self.adapters[name] for name in active] + ([self.posture] if self.posture is not None else [])
        # the pool tasks compute their own kinematics; pink's limits and posture need only q
        configuration = pink.Configuration(self.pool.robot.model, self.data, q, copy_data=False, forward_kinematics=False)
        try:
            v = pink.solve_ik(configuration, tasks, self.dt, solver=PINK_SOLVER, damping=PINK_DAMPING, limits=self.limits,
                              constraints=[self.support], safety_break=False)
        except Exception as err:  # pink's NoSolutionFound and qpsolvers' errors
            msg = f"{self.motion.name}: pink failed at t={t:.3f} s ({type(err).__name__}: {err})"
            raise SolverError(msg) from err
        if not np.all(np.isfinite(v)):
            msg = f"{self.motion.name}: pink returned a non-finite velocity at t={t:.3f} s"
            raise SolverError(msg)
        return v

    def check_limits(self, q: np.ndarray, t: float) -> None:
        violations = self.pool.robot.joint_limit_violations(q)
        if violations:
            name, value, lower, upper = violations[0]
            msg = f"{self.motion.name}: joint {name} left its limits at t={t:.3f} s ({value:.4f} not in [{lower:.4f}, {upper:.4f}])"
            raise SolverError(msg)


def _simulate_pink(motion: PinkMotion, pool: TaskPool, q0: np.ndarray | None, resolved: dict[str, ResolvedTarget] | None,
                   check_limits: bool) -> PinkRun:
    _check(motion)
    model = pool.robot.model
    q = np.array(pool.robot.q_reference if q0 is None else q0, dtype=float)
    controller = _Controller(motion, pool, q, dict(resolved or {}))
    steps = int(round(motion.duration_s * motion.rate_hz)) + 1
    configurations = np.zeros((steps, model.nq))
    velocities = np.zeros((steps, model.nv))
    errors = {spec.name: np.full((steps, pool[spec.name].dim), np.nan) for spec in motion.tasks}
    limit_samples = 0
    for k in range(steps):
        t = k * controller.dt
        active = controller.references(q, t)
        for name, error in active.items():
            errors[name][k] = error
        if check_limits:
            controller.check_limits(q, t)
        v = controller.velocity(q, list(active), t)
        configurations[k], velocities[k] = q, v
        limit_samples += _at_limit(pool.robot, q, v, motion)
        q = pin.integrate(model, q, v * controller.dt)
    return PinkRun(motion, np.arange(steps) * controller.dt, configurations, velocities, errors, controller.resolved, limit_samples)
