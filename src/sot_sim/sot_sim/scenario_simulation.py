"""Simulation of a scenario by the stack of tasks (eqs. 1, 3, 4) from the robot's reference posture."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from task_recognition.configuration import Configuration
from task_recognition.errors import ConfigError
from task_recognition.pool import TaskPool
from task_recognition.stack import SimulationResult, StackLevel, StackOfTasks
from task_recognition.tasks.posture_task import PostureTask

from .scenario_model import GroundTruthTask, Scenario, ScenarioRun, ScenarioSet, TargetKind
from .scenario_targets import resolve_target


def _initial_configuration(pool: TaskPool, q0: np.ndarray | None) -> np.ndarray:
    return np.array(pool.robot.q_reference if q0 is None else q0, dtype=float)


def build_stack(
    scenario: Scenario,
    pool: TaskPool,
    q0: np.ndarray | None = None,
    scenarios: ScenarioSet | None = None,
) -> StackOfTasks:
    """The scenario's :class:`StackOfTasks` with every target resolved and set on the pool's tasks.

    ``final_of`` targets need ``scenarios`` (the referenced scenario is simulated once, then cached). The pool's
    task objects are shared: this sets their targets, so build the stack right before simulating it.
    """
    q0 = _initial_configuration(pool, q0)
    finals: dict[str, list[float]] = {}
    for spec in scenario.stack:  # first every nested simulation, since it overwrites the pool's targets
        if spec.target.kind is TargetKind.FINAL_OF:
            if scenarios is None:
                msg = f"{scenario.source} scenario {scenario.id!r} task {spec.task!r}: final_of needs the scenario set"
                raise ConfigError(msg)
            ref_run = _reference_run(scenarios, spec.target.scenario, pool, q0)
            if spec.task not in ref_run.final_values:
                msg = f"{scenario.source} scenario {scenario.id!r} task {spec.task!r}: final_of {spec.target.scenario!r} has no final value of it"
                raise ConfigError(msg)
            finals[spec.task] = ref_run.final_values[spec.task]
    conf0 = Configuration(pool.robot, q0)
    targets = []
    for spec in scenario.stack:
        task = pool[spec.task]
        try:
            targets.append(resolve_target(spec, task, conf0, finals.get(spec.task)))
        except ConfigError as err:
            msg = f"{scenario.source} scenario {scenario.id!r}: {err}"
            raise ConfigError(msg) from err
    pool.support.hold(conf0)
    levels = []
    for spec, target in zip(scenario.stack, targets):
        task = pool[spec.task]
        try:
            task.set_target(target)
        except (ValueError, TypeError, IndexError) as err:
            msg = f"{scenario.source} scenario {scenario.id!r}: task {spec.task!r}: target {spec.target.to_dict()} does not fit a {task.kind} task ({err})"
            raise ConfigError(msg) from err
        levels.append(StackLevel(task, spec.gain))
    posture = None
    if scenario.posture_gain is not None:
        posture_task = PostureTask("posture", pool.robot)
        posture_task.hold(conf0)
        posture = StackLevel(posture_task, scenario.posture_gain)
    return StackOfTasks(pool.robot, levels, support=pool.support, posture=posture, joint_limits=scenario.joint_limits)


def _reference_run(scenarios: ScenarioSet, scenario_id: str, pool: TaskPool, q0: np.ndarray) -> "ScenarioRun":
    key = (scenario_id, pool.source, q0.tobytes())
    if key not in scenarios._final_cache:
        scenarios._final_cache[key] = simulate_scenario(scenarios[scenario_id], pool, scenarios=scenarios, q0=q0)
    return scenarios._final_cache[key]


def _published(result: SimulationResult, control_rate: float, publish_rate: float, pool: TaskPool, where: str) -> SimulationResult:
    """Every n-th sample of a motion controlled at ``control_rate`` (n = control_rate / publish_rate).

    The velocity of a published sample is the one that reaches the next published sample in one publish
    period (``pin.difference``), so that the :class:`SimulationResult` invariant holds at the publish rate.
    """
    ratio = control_rate / publish_rate
    n = int(round(ratio))
    if n < 1 or abs(ratio - n) > 1e-9:
        msg = f"{where}: control_rate_hz {control_rate:g} must be an integer multiple of rate_hz {publish_rate:g}"
        raise ConfigError(msg)
    q = result.configurations[::n]
    velocities = np.empty((q.shape[0], result.velocities.shape[1]))
    for k in range(q.shape[0] - 1):
        velocities[k] = pin.difference(pool.robot.model, q[k], q[k + 1]) * publish_rate
    velocities[-1] = result.velocities[::n][-1]
    return SimulationResult(
        times_s=result.times_s[::n].copy(),
        configurations=q.copy(),
        velocities=velocities,
        task_errors={name: e[::n].copy() for name, e in result.task_errors.items()},
        limit_violations=result.limit_violations,
        limited_samples=result.limited_samples,
    )


def _feature_values(pool: TaskPool, stacked: list[str], conf: Configuration) -> dict[str, list[float]]:
    """target_to_list of every pool feature at ``conf`` (gaze only if stacked: its value needs its point)."""
    out = {}
    for task in pool.tasks:
        if task.kind == "gaze" and task.name not in stacked:
            continue
        out[task.name] = task.target_to_list(task.current_value(conf))
    return out


def simulate_scenario(
    scenario: Scenario,
    pool: TaskPool,
    scenarios: ScenarioSet | None = None,
    q0: np.ndarray | None = None,
    duration_s: float | None = None,
    rate_hz: float | None = None,
) -> ScenarioRun:
    """Simulate ``scenario`` (eqs. 1, 3, 4) and return the motion with its ground truth.

    ``duration_s``/``rate_hz`` override the scenario's; ``final_of`` references always use the referenced
    scenario's own duration and rate. With ``scenario.control_rate_hz``, the stack runs at that rate and the
    result holds every n-th control sample (n = control rate / ``rate_hz``, an integer).
    """
    q0 = _initial_configuration(pool, q0)
    stack = build_stack(scenario, pool, q0, scenarios)
    ground_truth = [
        GroundTruthTask(
            name=lvl.task.name,
            order=k + 1,
            gain=None if spec.hold else float(spec.gain),
            hold=spec.hold,
            target=lvl.task.target_to_list(lvl.task.get_target()),
        )
        for k, (spec, lvl) in enumerate(zip(scenario.stack, stack.levels))
    ]
    publish_rate = rate_hz or scenario.rate_hz
    control_rate = scenario.control_rate_hz or publish_rate
    result = stack.simulate(q0, duration_s or scenario.duration_s, control_rate)
    if control_rate != publish_rate:
        result = _published(result, control_rate, publish_rate, pool, f"{scenario.source} scenario {scenario.id!r}")
    conf_end = Configuration(pool.robot, result.configurations[-1])
    names = scenario.task_names
    return ScenarioRun(
        scenario=scenario,
        result=result,
        ground_truth=ground_truth,
        final_values=_feature_values(pool, names, conf_end),
        final_errors={n: float(np.linalg.norm(result.task_errors[n][-1])) for n in names},
        initial_errors={n: float(np.linalg.norm(result.task_errors[n][0])) for n in names},
    )
