"""Frame position task (the paper's *grab*): e = p_f(q) - p* [m], world frame."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..configuration import Configuration
from ..robot import RobotModel
from .task import Task
from .vector import VectorTargetMixin


class PositionTask(VectorTargetMixin, Task):
    """Position of ``frame`` in the world (3-D). J = R · J_v, with J_v the linear rows of the body Jacobian."""

    dim = 3
    kind = "position"

    def __init__(self, name: str, robot: RobotModel, frame: str) -> None:
        super().__init__(name)
        self.frame = frame
        self.frame_id = robot.frame_id(frame)
        self.target = np.zeros(3)

    def current_value(self, conf: Configuration) -> np.ndarray:
        return conf.frame_placement(self.frame_id).translation.copy()

    def compute_error(self, conf: Configuration) -> np.ndarray:
        return conf.frame_placement(self.frame_id).translation - self.target

    def compute_jacobian(self, conf: Configuration) -> np.ndarray:
        rotation = conf.frame_placement(self.frame_id).rotation
        return rotation @ conf.frame_jacobian(self.frame_id)[:3]

    def offset_target(self, value: Any, offset: dict[str, Any]) -> np.ndarray:
        return self._offset_translation(value, offset)
