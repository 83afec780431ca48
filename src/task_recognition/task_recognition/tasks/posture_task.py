"""Joint posture task: e = q_a − q*_a over the controlled actuated joints [rad], J = selection of their columns.

The regularisation every real whole-body controller carries (the lowest level of a stack of tasks, or a
low-weight term of a QP), toward a reference posture — the start of the motion or a named SRDF state. Joints
below the root are 1-DoF (:class:`RobotModel` checks), so the difference is a plain subtraction.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..configuration import Configuration
from ..errors import ConfigError
from ..robot import RobotModel
from .task import Task
from .vector import VectorTargetMixin


class PostureTask(VectorTargetMixin, Task):
    """Angles of the robot's controlled actuated joints (locked joints excluded), in model order."""

    kind = "posture"

    def __init__(self, name: str, robot: RobotModel) -> None:
        super().__init__(name)
        model = robot.model
        joints = [model.getJointId(n) for n in robot.actuated_joints]
        controlled = [j for j in joints if robot.controlled_mask[model.joints[j].idx_v] > 0.0]
        self.q_indices = np.array([model.joints[j].idx_q for j in controlled], dtype=int)
        self.v_indices = np.array([model.joints[j].idx_v for j in controlled], dtype=int)
        self.dim = int(self.q_indices.size)
        self.nv = robot.nv
        self.target = np.asarray(robot.q_reference, dtype=float)[self.q_indices].copy()

    def current_value(self, conf: Configuration) -> np.ndarray:
        return conf.q[self.q_indices].copy()

    def compute_error(self, conf: Configuration) -> np.ndarray:
        return conf.q[self.q_indices] - self.target

    def compute_jacobian(self, conf: Configuration) -> np.ndarray:
        jac = np.zeros((self.dim, self.nv))
        jac[np.arange(self.dim), self.v_indices] = 1.0
        return jac

    def offset_target(self, value: Any, offset: dict[str, Any]) -> np.ndarray:
        if offset:
            msg = f"task {self.name}: a posture target takes no offset, got {offset!r}"
            raise ConfigError(msg)
        return np.asarray(value, dtype=float).copy()
