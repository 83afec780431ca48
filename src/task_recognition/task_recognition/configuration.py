"""One robot configuration with its kinematics computed once (pink's ``Configuration`` idea).

Tasks never call forward kinematics themselves: they ask a :class:`Configuration` for frame placements,
frame Jacobians and the centre of mass, all computed by pinocchio from the same ``q``.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from .robot import RobotModel


class Configuration:
    """Kinematic quantities of ``robot`` at ``q`` (nq,).

    Construction runs ``computeJointJacobians`` (which includes forward kinematics); a frame's placement
    (``updateFramePlacement`` of that frame alone), its Jacobian, the centre of mass and its Jacobian are
    computed on first request.
    Returned placements and arrays are never views of pinocchio's buffers, which the next call overwrites;
    frame placements and Jacobians are shared by the tasks of one configuration (read-only by convention).
    """

    def __init__(self, robot: RobotModel, q: np.ndarray, data: pin.Data | None = None) -> None:
        self.robot = robot
        self.model = robot.model
        self.data = data if data is not None else self.model.createData()
        self.q = np.array(q, dtype=float)
        pin.computeJointJacobians(self.model, self.data, self.q)
        self._com: np.ndarray | None = None
        self._jcom: np.ndarray | None = None
        self._frame_jacobians: dict[int, np.ndarray] = {}
        self._frame_placements: dict[int, pin.SE3] = {}

    def frame_placement(self, frame_id: int) -> pin.SE3:
        """``oMf``: placement of frame ``frame_id`` in the world (a copy, shared by the tasks of this frame)."""
        placement = self._frame_placements.get(frame_id)
        if placement is None:
            placement = pin.updateFramePlacement(self.model, self.data, frame_id)  # a copy
            self._frame_placements[frame_id] = placement
        return placement

    def frame_jacobian(self, frame_id: int) -> np.ndarray:
        """Body Jacobian of the frame (6, nv), ``pin.LOCAL``: maps q̇ to the frame twist [v; ω] in the frame."""
        jac = self._frame_jacobians.get(frame_id)
        if jac is None:
            jac = pin.getFrameJacobian(self.model, self.data, frame_id, pin.ReferenceFrame.LOCAL)  # a new array
            self._frame_jacobians[frame_id] = jac
        return jac

    def com(self) -> np.ndarray:
        """Centre-of-mass position in the world (3,) [m]."""
        self._compute_com()
        return self._com.copy()

    def com_jacobian(self) -> np.ndarray:
        """Jacobian of the centre of mass (3, nv) [m/rad]."""
        self._compute_com()
        return self._jcom.copy()

    def _compute_com(self) -> None:
        if self._jcom is None:
            self._jcom = pin.jacobianCenterOfMass(self.model, self.data, self.q, False)  # a new array
            self._com = self.data.com[0].copy()
