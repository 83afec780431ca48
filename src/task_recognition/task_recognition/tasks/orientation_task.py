"""Frame orientation task (the paper's *chest*): e = log3(R*ᵀ R_f(q)) (3,) [rad], J = Jlog3 · J_ω."""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin

from ..config import as_vector
from ..configuration import Configuration
from ..robot import RobotModel
from .task import Task


class OrientationTask(Task):
    """Orientation of ``frame`` in the world (3-D)."""

    dim = 3
    kind = "orientation"

    def __init__(self, name: str, robot: RobotModel, frame: str) -> None:
        super().__init__(name)
        self.frame = frame
        self.frame_id = robot.frame_id(frame)
        self.target = np.eye(3)

    def current_value(self, conf: Configuration) -> np.ndarray:
        return conf.frame_placement(self.frame_id).rotation.copy()

    def compute_error(self, conf: Configuration) -> np.ndarray:
        return pin.log3(self.target.T @ conf.frame_placement(self.frame_id).rotation)

    def compute_jacobian(self, conf: Configuration) -> np.ndarray:
        rel = self.target.T @ conf.frame_placement(self.frame_id).rotation
        return pin.Jlog3(rel) @ conf.frame_jacobian(self.frame_id)[3:]

    def set_target(self, target: Any) -> None:
        self.target = np.array(target, dtype=float).reshape(3, 3)

    def get_target(self) -> np.ndarray:
        return self.target.copy()

    def retract(self, value: Any, delta: np.ndarray) -> np.ndarray:
        return np.asarray(value) @ pin.exp3(np.asarray(delta, dtype=float))

    def offset_target(self, value: Any, offset: dict[str, Any]) -> np.ndarray:
        rpy = as_vector(offset.get("rpy", [0.0, 0.0, 0.0]), 3, f"task {self.name} offset.rpy")
        return pin.rpy.rpyToMatrix(*rpy) @ np.asarray(value)

    @staticmethod
    def target_to_list(target: Any) -> list[float]:
        """Quaternion ``[qx, qy, qz, qw]`` of the target rotation."""
        return [float(x) for x in pin.Quaternion(np.asarray(target)).coeffs()]

    @staticmethod
    def target_from_list(values: list[float]) -> np.ndarray:
        x, y, z, w = values
        return pin.Quaternion(w, x, y, z).normalized().toRotationMatrix()
