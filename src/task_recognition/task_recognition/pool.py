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

``type`` is one of :data:`task_recognition.tasks.TASK_TYPES`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .config import load_yaml, require
from .errors import ConfigError, TaskRecognitionError
from .robot import RobotModel, load_robot
from .tasks import TASK_TYPES, Task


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


@dataclass
class TaskPool:
    """The robot, its support constraint and the candidate tasks (in file order)."""

    robot: RobotModel
    support: Task
    tasks: list[Task]
    source: str

    @property
    def names(self) -> list[str]:
        return [task.name for task in self.tasks]

    def __getitem__(self, name: str) -> Task:
        for task in self.tasks:
            if task.name == name:
                return task
        msg = f"task pool {self.source} has no task {name!r} (has: {', '.join(self.names)})"
        raise ConfigError(msg)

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
    return TaskPool(robot=robot, support=support, tasks=tasks, source=where)
