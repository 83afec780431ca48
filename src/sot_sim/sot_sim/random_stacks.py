"""Random feasible stacks of pool tasks, for the benchmarks and the other generators (pink)."""

from __future__ import annotations

from typing import Any

import numpy as np

from task_recognition.errors import ConfigError, SolverError
from task_recognition.pool import TaskPool
from task_recognition.stack import JointLimitMode
from task_recognition.tasks import Task

from .scenario_model import DEFAULT_HOLD_GAIN, DEFAULT_RATE_HZ, GAIN_RANGE, Scenario, ScenarioRun, TargetKind, TargetSpec, TaskSpec
from .scenario_simulation import simulate_scenario


def _frame_joint(pool: TaskPool, task: Task) -> int | None:
    """The joint a task's frame is rigidly attached to (None for frame-less tasks such as the CoM)."""
    frame_id = getattr(task, "frame_id", None)
    if frame_id is None:
        return None
    return int(pool.robot.model.frames[frame_id].parentJoint)


def _random_target(rng: np.random.Generator, task: Task, hold: bool) -> TargetSpec:
    if hold:
        return TargetSpec(TargetKind.HOLD)
    kind = task.kind
    if kind == "gaze":
        point = [rng.uniform(1.0, 3.0), rng.uniform(-0.8, 0.8), rng.uniform(0.6, 1.8)]
        return TargetSpec(TargetKind.RELATIVE, offset={"point": [round(float(x), 4) for x in point]})
    offset: dict[str, Any] = {}
    if kind in ("position", "placement"):
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        scale = 0.05 if task.name == "head" else rng.uniform(0.1, 0.25)
        offset["translation"] = [round(float(x), 4) for x in direction * scale]
    if kind == "com":
        offset["translation"] = [round(float(x), 4) for x in (rng.uniform(-0.02, 0.02), rng.uniform(-0.02, 0.02), rng.uniform(-0.06, 0.0))]
    if kind in ("placement", "orientation"):
        offset["rpy"] = [round(float(x), 4) for x in rng.uniform(-0.3, 0.3, size=3)]
    if kind == "relative_placement":
        return TargetSpec(TargetKind.HOLD)  # moving a foot relative to the other is not a standing motion
    return TargetSpec(TargetKind.RELATIVE, offset=offset)


def random_task_specs(
    rng: np.random.Generator, pool: TaskPool, min_tasks: int, max_tasks: int, hold_probability: float
) -> list[TaskSpec]:
    """``min_tasks``-``max_tasks`` pool tasks in a random order, with random targets and gains.

    No two tasks act on frames attached to the same joint (e.g. not grab and screw of one hand, not gaze and
    head); gains are uniform in :data:`GAIN_RANGE`; ``two_feet`` and a fraction ``hold_probability`` of the
    others (never gaze) are hold tasks. Shared by every generator of random motions (stack of tasks, pink).
    """
    count = int(rng.integers(min_tasks, max_tasks + 1))
    order = rng.permutation(len(pool.tasks))
    chosen: list[Task] = []
    joints: set[int] = set()
    for k in order:
        task = pool.tasks[int(k)]
        joint = _frame_joint(pool, task)
        if joint is not None and joint in joints:
            continue
        chosen.append(task)
        if joint is not None:
            joints.add(joint)
        if len(chosen) == count:
            break
    specs = []
    for task in chosen:
        hold = task.kind == "relative_placement" or (task.kind != "gaze" and bool(rng.random() < hold_probability))
        target = _random_target(rng, task, hold)
        gain = DEFAULT_HOLD_GAIN if target.kind is TargetKind.HOLD else round(float(rng.uniform(*GAIN_RANGE)), 3)
        specs.append(TaskSpec(task.name, gain, target))
    return specs


def random_stack(
    rng: np.random.Generator,
    pool: TaskPool,
    min_tasks: int = 2,
    max_tasks: int = 6,
    scenario_id: str = "random",
    hold_probability: float = 0.3,
    rate_hz: float = DEFAULT_RATE_HZ,
    max_attempts: int = 50,
    convergence: float = 0.05,
    posture_gain: float | None = None,
    joint_limits: JointLimitMode = JointLimitMode.NONE,
    control_rate_hz: float | None = None,
    min_limited_share: float = 0.0,
    required_tasks: tuple[str, ...] = (),
) -> ScenarioRun:
    """A random feasible stack of ``min_tasks``-``max_tasks`` pool tasks (:func:`random_task_specs`; priorities
    are their random order), simulated. Stacks whose motion leaves the joint limits, diverges or does not
    converge (every moving task's error below ``convergence`` of its initial one) are redrawn.

    ``posture_gain``, ``joint_limits``, ``control_rate_hz`` are the :class:`Scenario`'s; with enforced joint
    limits, stacks on which the limits act on fewer than ``min_limited_share`` of the control samples are
    redrawn too, and so are draws without every task of ``required_tasks`` (before simulating them).
    """
    for _ in range(max_attempts):
        specs = random_task_specs(rng, pool, min_tasks, max_tasks, hold_probability)
        if not set(required_tasks) <= {s.task for s in specs}:
            continue
        moving = [s.gain for s in specs if not s.hold]
        if not moving:
            continue
        duration = float(np.clip(3.5 / min(moving), 2.0, 7.0))  # ~97 % convergence of the slowest task
        scenario = Scenario(scenario_id, tuple(specs), duration, rate_hz, "random stack", "random_stack",
                            posture_gain=posture_gain, joint_limits=joint_limits, control_rate_hz=control_rate_hz)
        try:
            run = simulate_scenario(scenario, pool)
        except (SolverError, ConfigError):
            continue
        if run.result.limit_violations or not np.all(np.isfinite(run.result.configurations)):
            continue
        control_samples = (run.result.times_s.size - 1) * (control_rate_hz or rate_hz) / rate_hz + 1
        if run.result.limited_samples < min_limited_share * control_samples:
            continue
        if all(run.final_errors[s.task] <= max(convergence * run.initial_errors[s.task], 1e-4) for s in specs):
            return run
    msg = f"random_stack: no feasible stack found in {max_attempts} attempts"
    raise SolverError(msg)


def random_scenarios(seed: int, count: int, pool: TaskPool, **kwargs: Any) -> list[Scenario]:
    """``count`` feasible random scenarios (ids ``r000``, ``r001``, ...), reproducible from ``seed``."""
    rng = np.random.default_rng(seed)
    return [random_stack(rng, pool, scenario_id=f"r{k:03d}", **kwargs).scenario for k in range(count)]
