"""Centre-of-mass task: e = c(q) - c* [m], J = ∂c/∂q."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..configuration import Configuration
from .task import Task
from .vector import VectorTargetMixin


class ComTask(VectorTargetMixin, Task):
    """Position of the robot's centre of mass in the world frame (3-D)."""

    dim = 3
    kind = "com"

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.target = np.zeros(3)

    def current_value(self, conf: Configuration) -> np.ndarray:
        return conf.com()

    def compute_error(self, conf: Configuration) -> np.ndarray:
        return conf.com() - self.target

    def compute_jacobian(self, conf: Configuration) -> np.ndarray:
        return conf.com_jacobian()

    def offset_target(self, value: Any, offset: dict[str, Any]) -> np.ndarray:
        return self._offset_translation(value, offset)
