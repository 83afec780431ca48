"""Target resolution: a scenario's target form (hold, absolute, relative, final_of) as a task's own target."""

from __future__ import annotations

from typing import Any

from task_recognition.configuration import Configuration
from task_recognition.errors import ConfigError, TaskRecognitionError
from task_recognition.tasks import Task

from .scenario_model import TargetKind, TaskSpec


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
