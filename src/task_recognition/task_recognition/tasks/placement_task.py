"""Frame placement task (the paper's *screw* and *head*): e = log6(oMdes⁻¹ oMf(q)) (6,), [m, rad].

With the body Jacobian J_f (LOCAL), ė = Jlog6(dMf) J_f q̇ (pinocchio's notation: dMf = oMdes⁻¹ oMf).
"""

from __future__ import annotations


import numpy as np
import pinocchio as pin

from ..configuration import Configuration
from ..robot import RobotModel
from .se3 import PlacementTargetMixin
from .task import Task


class PlacementTask(PlacementTargetMixin, Task):
    """Position and orientation of ``frame`` in the world (6-D)."""

    dim = 6
    kind = "placement"

    def __init__(self, name: str, robot: RobotModel, frame: str) -> None:
        super().__init__(name)
        self.frame = frame
        self.frame_id = robot.frame_id(frame)
        self.target = pin.SE3.Identity()

    def current_value(self, conf: Configuration) -> pin.SE3:
        return pin.SE3(conf.frame_placement(self.frame_id))

    def compute_error(self, conf: Configuration) -> np.ndarray:
        dMf = self.target.actInv(conf.frame_placement(self.frame_id))
        return pin.log6(dMf).vector

    def compute_jacobian(self, conf: Configuration) -> np.ndarray:
        dMf = self.target.actInv(conf.frame_placement(self.frame_id))
        return pin.Jlog6(dMf) @ conf.frame_jacobian(self.frame_id)

    @property
    def subsumed_kinds(self) -> tuple[str, ...]:
        return ("position", "orientation", "gaze")

