"""Relative placement task (the paper's *two feet*): e = log6(rMr*⁻¹ · (oMref⁻¹ oMf)) (6,) [m, rad].

With ``refMf = oMref⁻¹ oMf``, the twist of ``frame`` relative to ``reference_frame`` expressed in ``frame``
is ``ν = J_f q̇ - Ad(fMref) J_ref q̇``, so J = Jlog6(dMf) (J_f - Ad(fMref) J_ref).
"""

from __future__ import annotations


import numpy as np
import pinocchio as pin

from ..configuration import Configuration
from ..robot import RobotModel
from .se3 import PlacementTargetMixin
from .task import Task


class RelativePlacementTask(PlacementTargetMixin, Task):
    """Placement of ``frame`` expressed in ``reference_frame`` (6-D)."""

    dim = 6
    kind = "relative_placement"

    def __init__(self, name: str, robot: RobotModel, frame: str, reference_frame: str) -> None:
        super().__init__(name)
        self.frame, self.reference_frame = frame, reference_frame
        self.frame_id = robot.frame_id(frame)
        self.reference_id = robot.frame_id(reference_frame)
        self.target = pin.SE3.Identity()

    def current_value(self, conf: Configuration) -> pin.SE3:
        return conf.frame_placement(self.reference_id).actInv(conf.frame_placement(self.frame_id))

    def compute_error(self, conf: Configuration) -> np.ndarray:
        return pin.log6(self.target.actInv(self.current_value(conf))).vector

    def compute_jacobian(self, conf: Configuration) -> np.ndarray:
        refMf = self.current_value(conf)
        relative = conf.frame_jacobian(self.frame_id) - refMf.inverse().action @ conf.frame_jacobian(self.reference_id)
        return pin.Jlog6(self.target.actInv(refMf)) @ relative

