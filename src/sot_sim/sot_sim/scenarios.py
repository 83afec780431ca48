"""Scenarios of the simulated stack of tasks: the nine motions of the paper's Table I, and random stacks.

A scenario is an ordered stack of pool tasks (highest priority first; the support constraint on the left sole
is always above it, implicitly), each with an exponential-decrease gain λ [1/s] (eq. 1) and a target. It is
simulated by :class:`task_recognition.stack.StackOfTasks` (eqs. 3-4) from the robot's reference posture.

File format (``config/scenarios.yaml``)::

    pool: task_pool.yaml          # relative to this file
    defaults: {duration_s: 3.0, rate_hz: 200.0, hold_gain: 2.0}
    scenarios:
      "2a":
        description: ...
        stack:                    # priority order
          - {task: right_grab, gain: 2.0, target: {relative: {translation: [0.25, 0.05, 0.15]}}}
          - {task: com, target: {hold: true}}

Target forms:

* ``hold: true`` — the task keeps its initial value (balance, feet, chest). Its gain is ``defaults.hold_gain``
  unless given; the ground truth reports ``gain: null`` for it since its error stays ~0.
* ``absolute: [...]`` — :meth:`Task.target_from_list` of the list.
* ``relative: {...}`` — :meth:`Task.offset_target` of the initial value (``translation``/``rpy`` in the world
  frame; for gaze ``point`` [m] and optional ``image``).
* ``final_of: <id>`` (+ optional ``offset: {...}``) — the task's feature value at the end of scenario ``<id>``
  (simulated first), optionally displaced by ``offset`` as for ``relative``.

What real stacks add (optional per scenario, or in ``defaults``; absent = the paper's stack, unchanged):

* ``posture_gain: 0.5`` — a lowest-priority posture level toward the initial posture, gain [1/s]; it is
  regularisation, never part of the ground truth;
* ``joint_limits: clamp | lock`` — joint position limits handled as SoT implementations do
  (:class:`task_recognition.stack.JointLimitMode`);
* ``control_rate_hz: 1000`` — the stack runs at this rate and the motion is published at ``rate_hz`` (an
  integer divisor of it): every n-th control sample.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from task_recognition.config import load_yaml, require
from task_recognition.configuration import Configuration
from task_recognition.errors import ConfigError, SolverError, TaskRecognitionError
from task_recognition.pool import TaskPool, load_pool
from task_recognition.stack import JointLimitMode, SimulationResult, StackLevel, StackOfTasks
from task_recognition.tasks import Task
from task_recognition.tasks.posture_task import PostureTask
from task_recognition.trajectory import JointTrajectory

DEFAULT_DURATION_S = 3.0
DEFAULT_RATE_HZ = 200.0
DEFAULT_HOLD_GAIN = 2.0  # [1/s]
IDENTIFIABILITY_TOLERANCE_RAD = 1e-4  # max |Δq| below which removing a task "does not change the motion"
GAIN_RANGE = (0.5, 5.0)  # [1/s] allowed gains (paper's motions use varied gains)


class TargetKind(enum.Enum):
    """How a task's target is obtained."""

    HOLD = "hold"
    ABSOLUTE = "absolute"
    RELATIVE = "relative"
    FINAL_OF = "final_of"


@dataclass(frozen=True)
class TargetSpec:
    """A target as written in the scenario file (resolved against the initial posture by :func:`build_stack`)."""

    kind: TargetKind
    values: tuple[float, ...] = ()  # ABSOLUTE
    offset: dict[str, Any] = field(default_factory=dict)  # RELATIVE, FINAL_OF (may be empty)
    scenario: str = ""  # FINAL_OF

    def to_dict(self) -> dict[str, Any]:
        if self.kind is TargetKind.HOLD:
            return {"hold": True}
        if self.kind is TargetKind.ABSOLUTE:
            return {"absolute": list(self.values)}
        if self.kind is TargetKind.RELATIVE:
            return {"relative": dict(self.offset)}
        out: dict[str, Any] = {"final_of": self.scenario}
        if self.offset:
            out["offset"] = dict(self.offset)
        return out


@dataclass(frozen=True)
class TaskSpec:
    """One level of a scenario's stack."""

    task: str
    gain: float  # [1/s]
    target: TargetSpec

    @property
    def hold(self) -> bool:
        return self.target.kind is TargetKind.HOLD


@dataclass(frozen=True)
class Scenario:
    """An ordered stack of tasks with gains and targets, simulated for ``duration_s`` at ``rate_hz``."""

    id: str
    stack: tuple[TaskSpec, ...]
    duration_s: float = DEFAULT_DURATION_S
    rate_hz: float = DEFAULT_RATE_HZ
    description: str = ""
    source: str = "scenario"
    posture_gain: float | None = None  # [1/s] lowest-priority posture level toward the initial posture
    joint_limits: JointLimitMode = JointLimitMode.NONE
    control_rate_hz: float | None = None  # None: the stack runs at rate_hz

    @property
    def task_names(self) -> list[str]:
        return [spec.task for spec in self.stack]

    def without(self, name: str) -> "Scenario":
        """The same scenario with task ``name`` removed from the stack."""
        return replace(self, stack=tuple(s for s in self.stack if s.task != name))


@dataclass
class ScenarioSet:
    """The scenarios of one file, by id (file order kept), and the task pool file they refer to."""

    scenarios: dict[str, Scenario]
    pool_file: Path
    source: str
    _final_cache: dict[tuple, "ScenarioRun"] = field(default_factory=dict, repr=False)

    @property
    def ids(self) -> list[str]:
        return list(self.scenarios)

    def __getitem__(self, scenario_id: str) -> Scenario:
        try:
            return self.scenarios[str(scenario_id)]
        except KeyError:
            msg = f"{self.source}: no scenario {scenario_id!r} (has: {', '.join(self.scenarios)})"
            raise ConfigError(msg) from None

    def __iter__(self):
        return iter(self.scenarios.values())

    def __len__(self) -> int:
        return len(self.scenarios)

    def load_pool(self) -> TaskPool:
        """The task pool named by the file (``pool:`` entry)."""
        return load_pool(self.pool_file)


@dataclass(frozen=True)
class GroundTruthTask:
    """A task of the executed stack as the recognizer should find it (``order`` 1 = highest priority)."""

    name: str
    order: int
    gain: float | None  # [1/s]; None for a hold task
    hold: bool
    target: list[float]

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "order": self.order, "gain": self.gain, "hold": self.hold, "target": self.target}


@dataclass
class ScenarioRun:
    """A simulated scenario: the motion, its ground truth and the final values of the pool's features."""

    scenario: Scenario
    result: SimulationResult
    ground_truth: list[GroundTruthTask]
    final_values: dict[str, list[float]]  # task name -> target_to_list(feature value at the last sample)
    final_errors: dict[str, float]  # stacked task name -> |e| at the last sample
    initial_errors: dict[str, float]  # stacked task name -> |e| at the first sample

    def ground_truth_dict(self) -> dict[str, Any]:
        """``{"scenario": id, "tasks": [...]}``: the JSON published on ``ground_truth`` and stored in bags."""
        return {"scenario": self.scenario.id, "tasks": [task.to_dict() for task in self.ground_truth]}

    def trajectory(self, robot_actuated_joints: list[str], root_nq: int = 7) -> JointTrajectory:
        """The motion as a :class:`JointTrajectory` (actuated joints in model order, base placement)."""
        q = self.result.configurations  # (T, nq)
        base = q[:, :7].copy() if root_nq == 7 else None
        return JointTrajectory(self.result.times_s.copy(), list(robot_actuated_joints), q[:, root_nq:].copy(), base,
                               source=f"scenario {self.scenario.id}")

    def joint_velocities(self, root_nv: int = 6) -> np.ndarray:
        """Actuated-joint velocities (T, n) [rad/s]."""
        return self.result.velocities[:, root_nv:].copy()

    def max_limit_margin_rad(self, pool: TaskPool) -> float:
        """Smallest distance [rad] of any actuated joint to its limits along the motion (< 0: violated).

        Joints locked at a limit by the robot description (grippers) are ignored.
        """
        robot = pool.robot
        model = robot.model
        margins = []
        for name, iq in zip(robot.actuated_joints, robot.joint_q_indices(robot.actuated_joints)):
            if robot.controlled_mask[model.joints[model.getJointId(name)].idx_v] == 0.0:
                continue
            values = self.result.configurations[:, iq]
            margins.append(min(values.min() - model.lowerPositionLimit[iq], model.upperPositionLimit[iq] - values.max()))
        return float(min(margins))


# ----------------------------------------------------------------------------------------------- loading


def _parse_target(doc: Any, where: str) -> TargetSpec:
    if not isinstance(doc, dict) or len(set(doc) & {k.value for k in TargetKind}) != 1:
        msg = f"{where}: target must be a mapping with exactly one of {[k.value for k in TargetKind]}, got {doc!r}"
        raise ConfigError(msg)
    if "hold" in doc:
        if doc["hold"] is not True:
            msg = f"{where}: 'hold' must be true, got {doc['hold']!r}"
            raise ConfigError(msg)
        return TargetSpec(TargetKind.HOLD)
    if "absolute" in doc:
        values = doc["absolute"]
        try:
            arr = np.asarray(values, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            arr = np.array([np.nan])
        if arr.size == 0 or not np.all(np.isfinite(arr)):
            msg = f"{where}: 'absolute' must be a list of finite numbers, got {values!r}"
            raise ConfigError(msg)
        return TargetSpec(TargetKind.ABSOLUTE, values=tuple(float(x) for x in arr))
    offset_key = "relative" if "relative" in doc else "offset"
    offset = doc.get(offset_key, {}) or {}
    if not isinstance(offset, dict) or not set(offset) <= {"translation", "rpy", "point", "image"}:
        msg = f"{where}: '{offset_key}' must be a mapping of translation/rpy/point/image, got {offset!r}"
        raise ConfigError(msg)
    if "relative" in doc:
        return TargetSpec(TargetKind.RELATIVE, offset=dict(offset))
    return TargetSpec(TargetKind.FINAL_OF, offset=dict(offset), scenario=str(doc["final_of"]))


def _positive(value: Any, where: str) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        number = float("nan")
    if not np.isfinite(number) or number <= 0.0:
        msg = f"{where}: expected a positive number, got {value!r}"
        raise ConfigError(msg)
    return number


def _controller_options(doc: dict, where: str, defaults: dict[str, Any]) -> dict[str, Any]:
    """``posture_gain``, ``joint_limits``, ``control_rate_hz`` of a scenario (or of ``defaults``)."""
    out = dict(defaults)
    if doc.get("posture_gain") is not None:
        out["posture_gain"] = _positive(doc["posture_gain"], f"{where} posture_gain")
    if doc.get("joint_limits") is not None:
        try:
            out["joint_limits"] = JointLimitMode(str(doc["joint_limits"]))
        except ValueError:
            msg = f"{where} joint_limits: must be one of {[m.value for m in JointLimitMode]}, got {doc['joint_limits']!r}"
            raise ConfigError(msg) from None
    if doc.get("control_rate_hz") is not None:
        out["control_rate_hz"] = _positive(doc["control_rate_hz"], f"{where} control_rate_hz")
    return out


def load_scenarios(path: str | Path, pool_names: list[str] | None = None) -> ScenarioSet:
    """Load and validate a scenario file (see module docstring); errors name the file, scenario and key.

    ``pool_names`` (default: the names of the file's task pool, read without loading the robot) are the
    task names a stack may use.
    """
    path = Path(path)
    doc = load_yaml(path)
    src = str(path)
    pool_file = path.parent / str(require(doc, "pool", src))
    if pool_names is None:
        pool_doc = load_yaml(pool_file)
        pool_names = [str(t.get("name")) for t in require(pool_doc, "tasks", str(pool_file)) if isinstance(t, dict)]
    defaults = doc.get("defaults", {}) or {}
    if not isinstance(defaults, dict):
        msg = f"{src}: 'defaults' must be a mapping"
        raise ConfigError(msg)
    duration = _positive(defaults.get("duration_s", DEFAULT_DURATION_S), f"{src} defaults.duration_s")
    rate = _positive(defaults.get("rate_hz", DEFAULT_RATE_HZ), f"{src} defaults.rate_hz")
    hold_gain = _positive(defaults.get("hold_gain", DEFAULT_HOLD_GAIN), f"{src} defaults.hold_gain")
    controller = _controller_options(defaults, f"{src} defaults", {})
    entries = require(doc, "scenarios", src)
    if not isinstance(entries, dict) or not entries:
        msg = f"{src}: 'scenarios' must be a non-empty mapping of id -> scenario"
        raise ConfigError(msg)
    scenarios: dict[str, Scenario] = {}
    for raw_id, entry in entries.items():
        sid = str(raw_id)
        where = f"{src} scenario {sid!r}"
        if not isinstance(entry, dict):
            msg = f"{where}: must be a mapping"
            raise ConfigError(msg)
        levels = require(entry, "stack", where)
        if not isinstance(levels, list) or not levels:
            msg = f"{where}: 'stack' must be a non-empty list"
            raise ConfigError(msg)
        specs = []
        for i, level in enumerate(levels):
            lwhere = f"{where} stack[{i}]"
            if not isinstance(level, dict):
                msg = f"{lwhere}: must be a mapping with task, gain, target"
                raise ConfigError(msg)
            name = str(require(level, "task", lwhere))
            lwhere = f"{where} task {name!r}"
            if name not in pool_names:
                msg = f"{lwhere}: not in the task pool {pool_file} (has: {', '.join(pool_names)})"
                raise ConfigError(msg)
            target = _parse_target(require(level, "target", lwhere), f"{lwhere} target")
            if "gain" in level:
                gain = _positive(level["gain"], f"{lwhere} gain")
            elif target.kind is TargetKind.HOLD:
                gain = hold_gain
            else:
                msg = f"{lwhere}: missing key 'gain' (only hold tasks may omit it)"
                raise ConfigError(msg)
            specs.append(TaskSpec(name, gain, target))
        names = [s.task for s in specs]
        if len(set(names)) != len(names):
            msg = f"{where}: a task appears twice in the stack ({names})"
            raise ConfigError(msg)
        scenarios[sid] = Scenario(
            id=sid,
            stack=tuple(specs),
            duration_s=_positive(entry.get("duration_s", duration), f"{where} duration_s"),
            rate_hz=_positive(entry.get("rate_hz", rate), f"{where} rate_hz"),
            description=str(entry.get("description", "")).strip(),
            source=src,
            **_controller_options(entry, where, controller),
        )
    _check_references(scenarios, src)
    return ScenarioSet(scenarios=scenarios, pool_file=pool_file, source=src)


def _check_references(scenarios: dict[str, Scenario], src: str) -> None:
    """``final_of`` must name an existing scenario, that stacks the same task, without cycles."""
    for scenario in scenarios.values():
        for spec in scenario.stack:
            if spec.target.kind is not TargetKind.FINAL_OF:
                continue
            ref = scenarios.get(spec.target.scenario)
            where = f"{src} scenario {scenario.id!r} task {spec.task!r} target.final_of"
            if ref is None:
                msg = f"{where}: no scenario {spec.target.scenario!r} (has: {', '.join(scenarios)})"
                raise ConfigError(msg)
    for sid in scenarios:
        seen: list[str] = []
        stack = [sid]
        while stack:
            current = stack.pop()
            if current in seen:
                continue
            seen.append(current)
            for spec in scenarios[current].stack:
                if spec.target.kind is TargetKind.FINAL_OF:
                    if spec.target.scenario == sid:
                        msg = f"{src} scenario {sid!r}: final_of references form a cycle through {current!r}"
                        raise ConfigError(msg)
                    stack.append(spec.target.scenario)


# ------------------------------------------------------------------------------------------ simulation


def _initial_configuration(pool: TaskPool, q0: np.ndarray | None) -> np.ndarray:
    return np.array(pool.robot.q_reference if q0 is None else q0, dtype=float)


def resolve_target(spec: TaskSpec, task: Task, conf0: Configuration, final_value: list[float] | None = None) -> Any:
    """The target of ``spec`` for ``task`` at the initial configuration ``conf0`` (task's own representation)."""
    where = f"task {spec.task!r}"
    target = spec.target
    try:
        if target.kind is TargetKind.HOLD:
            if task.kind == "gaze":  # its value depends on a gazed point that a hold does not define
                msg = f"{where}: a gaze task cannot hold; give the point: relative: {{point: [x, y, z]}}"
                raise ConfigError(msg)
            return task.current_value(conf0)
        if target.kind is TargetKind.ABSOLUTE:
            return task.target_from_list(list(target.values))
        if target.kind is TargetKind.RELATIVE:
            if task.kind == "gaze" and "point" not in target.offset:
                msg = f"{where}: a gaze target needs its world point: relative: {{point: [x, y, z]}}"
                raise ConfigError(msg)
            return task.offset_target(task.current_value(conf0), target.offset)
        if final_value is None:
            msg = f"{where}: final value of scenario {target.scenario!r} is unknown"
            raise ConfigError(msg)
        value = task.target_from_list(final_value)
        return task.offset_target(value, target.offset) if target.offset else value
    except ConfigError:
        raise
    except TaskRecognitionError as err:
        raise ConfigError(f"{where}: {err}") from err
    except (ValueError, TypeError, IndexError) as err:
        msg = f"{where}: target {target.to_dict()} does not fit a {task.kind} task ({err})"
        raise ConfigError(msg) from err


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


# ------------------------------------------------------------------------------------- identifiability


@dataclass(frozen=True)
class IdentifiabilityCheck:
    """Whether removing ``task`` from the stack changes the motion (max |Δq| over the actuated joints [rad])."""

    task: str
    max_joint_change_rad: float
    identifiable: bool


def identifiable_tasks(
    run: ScenarioRun,
    pool: TaskPool,
    scenarios: ScenarioSet | None = None,
    tolerance_rad: float = IDENTIFIABILITY_TOLERANCE_RAD,
) -> list[IdentifiabilityCheck]:
    """For each task of ``run``'s stack: re-simulate without it (other targets unchanged) and compare.

    A task whose removal changes no joint by more than ``tolerance_rad`` over the motion leaves no trace in
    it and cannot be recognised from it.
    """
    scenario = run.scenario
    targets = {gt.name: gt.target for gt in run.ground_truth}
    duration = float(run.result.times_s[-1])
    rate = 1.0 / float(run.result.times_s[1] - run.result.times_s[0])
    q0 = run.result.configurations[0]
    root = pool.robot.root_nq
    checks = []
    for name in scenario.task_names:
        reduced = replace(
            scenario,
            stack=tuple(TaskSpec(s.task, s.gain, TargetSpec(TargetKind.ABSOLUTE, tuple(targets[s.task])))
                        for s in scenario.stack if s.task != name),
            duration_s=duration,
            rate_hz=rate,
        )
        if reduced.stack:
            other = simulate_scenario(reduced, pool, scenarios, q0=q0, duration_s=duration, rate_hz=rate)
            change = float(np.max(np.abs(other.result.configurations[:, root:] - run.result.configurations[:, root:])))
        else:
            change = float(np.max(np.abs(run.result.configurations[:, root:] - q0[root:])))
        checks.append(IdentifiabilityCheck(name, change, change >= tolerance_rad))
    return checks


# ------------------------------------------------------------------------------------- random stacks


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


