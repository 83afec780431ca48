"""Gaze task: bring a world point to given image-plane coordinates of a camera frame (2-D).

With ``p_c = (x, y, z) = cMo · p`` the point in the camera (optical) frame, the feature is the normalised
image point ``s = (x/z, y/z)`` and e = s - s* (unitless). For a world-fixed point and a camera twist
[v; ω] (LOCAL), ṗ_c = -v + [p_c]ₓ ω, so J = L(p_c) [-I, [p_c]ₓ] J_c with the interaction matrix
L = [[1/z, 0, -x/z²], [0, 1/z, -y/z²]].

The Jacobian depends on the gazed point p: the recognizer has to estimate it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..config import as_vector
from ..configuration import Configuration
from ..errors import SolverError
from ..robot import RobotModel
from .task import Task

MIN_DEPTH = 1e-3  # [m] a point closer to (or behind) the optical centre cannot be gazed at


@dataclass
class GazeTarget:
    """The gazed world point [m] and where it should appear in the image (normalised coordinates)."""

    point: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 1.0]))  # (3,) world [m]
    image: np.ndarray = field(default_factory=lambda: np.zeros(2))  # (2,) [x/z, y/z]


def image_jacobian(p_c: np.ndarray, camera_jacobian: np.ndarray) -> np.ndarray:
    """J = L(p_c) [-I, [p_c]ₓ] J_c for a batch: p_c (..., T, 3) [m], J_c (T, 6, nv) LOCAL -> (..., T, 2, nv) (for
    each leading index of p_c: the same values as one at a time).

    The depths must be positive (callers check); this is the one implementation of the gaze Jacobian (its twist
    part is :func:`twist_jacobian`).
    """
    return twist_jacobian(p_c) @ camera_jacobian


def twist_jacobian(p_c: np.ndarray) -> np.ndarray:
    """∂s/∂[v; ω] = L(p_c) [-I, [p_c]ₓ] (..., T, 2, 6): the image point's velocity per camera twist (LOCAL), for
    points p_c (..., T, 3) [m] in the camera frame with positive depths."""
    x, y, z = p_c[..., 0], p_c[..., 1], p_c[..., 2]
    inv_z = 1.0 / z
    # rows of L [-I, [p]x]: ∂s/∂v = L·(-I) and ∂s/∂ω = L·[p]x, written out per component
    jac_twist = np.zeros(p_c.shape[:-1] + (2, 6))
    jac_twist[..., 0, 0] = -inv_z
    jac_twist[..., 0, 2] = x * inv_z**2
    jac_twist[..., 1, 1] = -inv_z
    jac_twist[..., 1, 2] = y * inv_z**2
    jac_twist[..., 0, 3] = x * y * inv_z**2
    jac_twist[..., 0, 4] = -(1.0 + x**2 * inv_z**2)
    jac_twist[..., 0, 5] = y * inv_z
    jac_twist[..., 1, 3] = 1.0 + y**2 * inv_z**2
    jac_twist[..., 1, 4] = -x * y * inv_z**2
    jac_twist[..., 1, 5] = -x * inv_z
    return jac_twist


class GazeTask(Task):
    """Image coordinates of ``target.point`` in ``frame`` (an optical frame: z forward)."""

    dim = 2
    kind = "gaze"

    def __init__(self, name: str, robot: RobotModel, frame: str) -> None:
        super().__init__(name)
        self.frame = frame
        self.frame_id = robot.frame_id(frame)
        self.target = GazeTarget()

    def point_in_camera(self, conf: Configuration, point: np.ndarray | None = None) -> np.ndarray:
        """The gazed point (or ``point``) expressed in the camera frame (3,) [m]."""
        return conf.frame_placement(self.frame_id).actInv(self.target.point if point is None else point)

    def image_point(self, conf: Configuration) -> np.ndarray:
        """s(q) = (x/z, y/z) of the gazed point."""
        p_c = self.point_in_camera(conf)
        if p_c[2] < MIN_DEPTH:
            msg = f"task {self.name}: gazed point is behind the camera (depth {p_c[2]:.4f} m)"
            raise SolverError(msg)
        return p_c[:2] / p_c[2]

    def current_value(self, conf: Configuration) -> GazeTarget:
        return GazeTarget(point=self.target.point.copy(), image=self.image_point(conf))

    def compute_error(self, conf: Configuration) -> np.ndarray:
        return self.image_point(conf) - self.target.image

    def compute_jacobian(self, conf: Configuration) -> np.ndarray:
        p_c = self.point_in_camera(conf)
        if p_c[2] < MIN_DEPTH:
            msg = f"task {self.name}: gazed point is behind the camera (depth {p_c[2]:.4f} m)"
            raise SolverError(msg)
        return image_jacobian(p_c[None], conf.frame_jacobian(self.frame_id)[None])[0]

    def set_target(self, target: Any) -> None:
        if not isinstance(target, GazeTarget):
            target = self.target_from_list(list(target))
        self.target = GazeTarget(np.array(target.point, dtype=float), np.array(target.image, dtype=float))

    def get_target(self) -> GazeTarget:
        return GazeTarget(self.target.point.copy(), self.target.image.copy())

    def retract(self, value: Any, delta: np.ndarray) -> GazeTarget:
        return GazeTarget(np.array(value.point), np.asarray(value.image) + np.asarray(delta, dtype=float))

    def offset_target(self, value: Any, offset: dict[str, Any]) -> GazeTarget:
        """``point`` (absolute world point [m]) and/or ``image`` (absolute image target); default centre."""
        point = value.point if "point" not in offset else as_vector(offset["point"], 3, f"task {self.name} point")
        image = as_vector(offset.get("image", [0.0, 0.0]), 2, f"task {self.name} image")
        return GazeTarget(np.array(point, dtype=float), image)

    @staticmethod
    def target_to_list(target: Any) -> list[float]:
        """``[px, py, pz, sx, sy]``: gazed world point [m], then its target image coordinates."""
        return [float(x) for x in np.concatenate([target.point, target.image])]

    @staticmethod
    def target_from_list(values: list[float]) -> GazeTarget:
        arr = np.asarray(values, dtype=float)
        return GazeTarget(arr[:3].copy(), arr[3:5].copy() if arr.size >= 5 else np.zeros(2))
