"""The task pool: every task the observed robot may run, loaded from ``config/task_pool.yaml``.

File format::

    robot: robot.yaml             # robot description, relative to this file
    support:                      # always-on support constraint, never reported as a task
      name: support
      type: placement
      frame: left_sole_link
    tasks:
      - {name: com, type: com}
      - {name: right_grab, type: position, frame: gripper_right_base_link}
      ...
    regularisation:               # optional: the posture task real controllers carry, never reported as a task
      name: posture
      type: posture
      references: [first_sample, half_sitting]   # the first sample and/or named SRDF states
    servo_lag:                    # optional: the joints lag the commanded ones through position servos
      max_time_constant_s: 0.1    # bound of each group's slowest servo's time constant (reverse_control.servo_lag)
      groups:                     # optional (default: one group): servos of one stiffness, by joint-name prefix
        legs: [leg]
        upper_body: [torso, arm, gripper, head]

``type`` is one of :data:`task_recognition.tasks.TASK_TYPES`.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from .config import load_yaml, require
from .errors import ConfigError, TaskRecognitionError
from .robot import RobotModel, load_robot, reflected_inertia
from .tasks import TASK_TYPES, Task
from .tasks.posture_task import PostureTask

FIRST_SAMPLE = "first_sample"  # regularisation reference: the posture of the motion's first sample


def make_task(spec: dict[str, Any], robot: RobotModel, where: str) -> Task:
    """Build one task from its YAML mapping (``name``, ``type`` and the frames its type needs)."""
    if not isinstance(spec, dict):
        msg = f"{where}: a task must be a mapping, got {spec!r}"
        raise ConfigError(msg)
    name = str(require(spec, "name", where))
    kind = str(require(spec, "type", f"{where} task {name!r}"))
    if kind not in TASK_TYPES:
        msg = f"{where} task {name!r}: unknown type {kind!r} (known: {', '.join(sorted(TASK_TYPES))})"
        raise ConfigError(msg)
    cls, keys = TASK_TYPES[kind]
    kwargs = {key: str(require(spec, key, f"{where} task {name!r}")) for key in keys}
    try:
        return cls(name, robot, **kwargs) if keys else cls(name)
    except TaskRecognitionError as err:
        msg = f"{where} task {name!r}: {err}"
        raise ConfigError(msg) from err


@dataclass(frozen=True)
class Regularisation:
    """The regularisation task the observed controller may carry below (or, in a QP, beside) its tasks: a joint
    posture task toward one of ``references`` (``first_sample`` or named SRDF states), with an unknown gain
    (zero allowed). It takes whatever freedom the tasks leave, so it is accounted for, never recognised."""

    name: str
    task: PostureTask
    references: tuple[str, ...]


@dataclass(frozen=True)
class ServoLag:
    """The servo lag the analysis accounts for (:mod:`.reverse_control.servo_lag`): the measured joints follow
    the commanded ones through position servos, in groups of one stiffness each; a group's time constant (that of
    its servo of largest reflected inertia; the others scale with the square root of theirs) is at most
    ``max_time_constant_s``."""

    max_time_constant_s: float
    profiles: np.ndarray  # (groups, nv) s_j = √(I_j / I_max) within each group, 0 outside it
    groups: tuple[str, ...] = ("servos",)  # the groups' names


@dataclass
class TaskPool:
    """The robot, its support constraint, the candidate tasks (in file order) and the optional regularisation."""

    robot: RobotModel
    support: Task
    tasks: list[Task]
    source: str
    regularisation: Regularisation | None = None
    servo_lag: ServoLag | None = None

    @property
    def names(self) -> list[str]:
        return [task.name for task in self.tasks]

    def __getitem__(self, name: str) -> Task:
        for task in self.tasks:
            if task.name == name:
                return task
        msg = f"task pool {self.source} has no task {name!r} (has: {', '.join(self.names)})"
        raise ConfigError(msg)

    def without(self, names: Iterable[str]) -> "TaskPool":
        """This pool without the tasks ``names`` (the robot, support and regularisation shared)."""
        drop = set(names)
        return replace(self, tasks=[task for task in self.tasks if task.name not in drop])

    def subsumed_by(self, name: str) -> list[str]:
        """Names of pool tasks whose error is a function of task ``name``'s.

        A placement task subsumes the position, orientation and gaze tasks of frames rigidly attached to its
        frame (same parent joint): ``right_screw`` ⊃ ``right_grab``, ``head`` ⊃ ``gaze``. Their rows lie in its
        row space, so they can never be told apart from it by the motion they explain.
        """
        task = self[name]
        joint = self._parent_joint(task)
        return [
            other.name
            for other in self.tasks
            if other is not task and other.kind in task.subsumed_kinds and joint is not None and self._parent_joint(other) == joint
        ]

    def _parent_joint(self, task: Task) -> int | None:
        frame_id = getattr(task, "frame_id", None)
        return None if frame_id is None else int(self.robot.model.frames[frame_id].parentJoint)


def load_pool(path: str | Path, robot: RobotModel | None = None) -> TaskPool:
    """Load a task pool file; ``robot`` overrides the file's ``robot:`` entry (to share one model)."""
    path = Path(path)
    doc = load_yaml(path)
    where = str(path)
    if robot is None:
        robot = load_robot(path.parent / str(require(doc, "robot", where)))
    support = make_task(require(doc, "support", where), robot, f"{where} support")
    specs = require(doc, "tasks", where)
    if not isinstance(specs, list) or not specs:
        msg = f"{where}: 'tasks' must be a non-empty list"
        raise ConfigError(msg)
    tasks = [make_task(spec, robot, f"{where} tasks[{i}]") for i, spec in enumerate(specs)]
    names = [t.name for t in tasks]
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        msg = f"{where}: duplicate task names {duplicates}"
        raise ConfigError(msg)
    regularisation = _regularisation(doc.get("regularisation"), robot, f"{where} regularisation")
    if regularisation is not None and regularisation.name in names:
        msg = f"{where}: regularisation {regularisation.name!r} has the name of a task"
        raise ConfigError(msg)
    servo_lag = _servo_lag(doc.get("servo_lag"), robot, f"{where} servo_lag")
    return TaskPool(robot=robot, support=support, tasks=tasks, source=where, regularisation=regularisation,
                    servo_lag=servo_lag)


def _servo_lag(spec: Any, robot: RobotModel, where: str) -> ServoLag | None:
    """The ``servo_lag:`` entry (absent: None): ``{max_time_constant_s: τ_max > 0, groups: {name: [prefix, ...]}}``
    (``groups`` optional: one group of every driven joint), with the time-constant profiles of the groups'
    servos (:func:`servo_profiles`)."""
    if spec is None:
        return None
    if not isinstance(spec, dict) or "max_time_constant_s" not in spec or not set(spec) <= {"max_time_constant_s", "groups"}:
        msg = f"{where}: must be a mapping with the key max_time_constant_s (and optional groups), got {spec!r}"
        raise ConfigError(msg)
    value = spec["max_time_constant_s"]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0.0 < float(value) < float("inf"):
        msg = f"{where}: max_time_constant_s must be a number > 0 [s], got {value!r}"
        raise ConfigError(msg)
    groups = spec.get("groups", {"servos": [""]})
    if (not isinstance(groups, dict) or not groups
            or not all(isinstance(p, list) and p and all(isinstance(x, str) for x in p) for p in groups.values())):
        msg = f"{where}: groups must map each group's name to a non-empty list of joint-name prefixes, got {groups!r}"
        raise ConfigError(msg)
    names = tuple(str(name) for name in groups)
    return ServoLag(float(value), servo_profiles(robot, [groups[n] for n in groups], where), names)


def servo_profiles(robot: RobotModel, groups: list[list[str]], where: str = "servo_lag") -> np.ndarray:
    """s_j = √(I_j / I_max,g) (groups, nv): for each group of driven joints (by joint-name prefix), the time
    constants of its servos (one stiffness and damping ratio) relative to its slowest one's (I_j the reflected
    inertia, :func:`reflected_inertia` with the robot's SRDF); 0 outside the group, on the free flyer and the
    locked joints (no servo) (:mod:`.reverse_control.servo_lag`). Every driven joint is in exactly one group."""
    model = robot.model
    driven = robot.controlled_mask > 0.0
    if robot.free_flyer:
        driven[:6] = False
    names = [""] * model.nv
    for j in range(1, model.njoints):
        if model.joints[j].nv == 1:
            names[model.joints[j].idx_v] = model.names[j]
    member = np.array([[driven[v] and any(names[v].startswith(p) for p in prefixes) for v in range(model.nv)]
                       for prefixes in groups])
    counts = member.sum(axis=0)
    if np.any(counts[driven] != 1) or np.any(member.sum(axis=1) == 0):
        bad = [names[v] for v in np.flatnonzero(driven & (counts != 1))]
        msg = f"{where}: every driven joint must be in exactly one group, and no group empty (joints in none or several: {bad})"
        raise ConfigError(msg)
    root = np.sqrt(np.maximum(reflected_inertia(robot, robot.srdf_path), 0.0))
    profiles = np.where(member, root, 0.0)
    return profiles / np.maximum(np.max(profiles, axis=1, keepdims=True), 1e-300)


def _regularisation(spec: Any, robot: RobotModel, where: str) -> Regularisation | None:
    """The ``regularisation:`` entry (absent: None): ``{name, type: posture, references: [...]}``."""
    if spec is None:
        return None
    if not isinstance(spec, dict):
        msg = f"{where}: must be a mapping, got {spec!r}"
        raise ConfigError(msg)
    name = str(require(spec, "name", where))
    kind = str(require(spec, "type", where))
    if kind != PostureTask.kind:
        msg = f"{where}: type must be {PostureTask.kind!r}, got {kind!r}"
        raise ConfigError(msg)
    references = spec.get("references", [FIRST_SAMPLE])
    if not isinstance(references, list) or not references:
        msg = f"{where}: references must be a non-empty list, got {references!r}"
        raise ConfigError(msg)
    states = [entry.key() for entry in robot.model.referenceConfigurations]
    for ref in references:
        if ref != FIRST_SAMPLE and ref not in states:
            msg = f"{where}: reference {ref!r} is neither {FIRST_SAMPLE!r} nor an SRDF state (has {states})"
            raise ConfigError(msg)
    return Regularisation(name, PostureTask(name, robot), tuple(str(r) for r in references))
