"""Kinematics of the whole task pool along a motion: per-sample Jacobians, camera placements (pinocchio)."""

from __future__ import annotations

import copy
from dataclasses import dataclass, field

import numpy as np

from ..configuration import Configuration
from ..motion import Motion
from ..pool import TaskPool
from ..tasks import GazeTask, Task
from ..tasks.gaze_task import MIN_DEPTH, image_jacobian


@dataclass
class PoolKinematics:
    """Per-sample kinematics of the pool along the motion.

    ``jacobians[name]`` is (T, k, nv) with locked-joint columns zeroed. Every task's target is its value at
    the first sample, so ``jacobians[name] @ q̇`` is the velocity of e(t) = s(t) ⊖ s(0). Gaze Jacobians depend
    on the gazed point and are rebuilt by :meth:`gaze_jacobian` from the camera placements and Jacobians.
    """

    tasks: dict[str, Task]
    initial_values: dict[str, object]
    jacobians: dict[str, np.ndarray]
    camera_rotations: dict[str, np.ndarray] = field(default_factory=dict)  # (T, 3, 3)
    camera_positions: dict[str, np.ndarray] = field(default_factory=dict)  # (T, 3)
    camera_jacobians: dict[str, np.ndarray] = field(default_factory=dict)  # (T, 6, nv)
    support: np.ndarray | None = None  # (T, 6, nv)

    def every(self, step: int) -> "PoolKinematics":
        """Every ``step``-th sample (see :meth:`Motion.every`)."""
        if step <= 1:
            return self
        sub = {name: arr[::step] for name, arr in self.jacobians.items()}
        return PoolKinematics(
            self.tasks,
            self.initial_values,
            sub,
            {n: a[::step] for n, a in self.camera_rotations.items()},
            {n: a[::step] for n, a in self.camera_positions.items()},
            {n: a[::step] for n, a in self.camera_jacobians.items()},
            None if self.support is None else self.support[::step],
        )

    def camera_points(self, name: str, point: np.ndarray) -> np.ndarray:
        """The world point ``point`` in the camera frame of gaze task ``name`` at every sample (T, 3)."""
        rel = point[None, :] - self.camera_positions[name]
        return np.einsum("tji,tj->ti", self.camera_rotations[name], rel)

    def gaze_jacobian(self, name: str, point: np.ndarray) -> np.ndarray:
        """Jacobian (T, 2, nv) of gaze task ``name`` when it gazes at world point ``point`` (3,) [m]."""
        p_c = self.camera_points(name, point)
        p_c[:, 2] = np.maximum(p_c[:, 2], MIN_DEPTH)
        return image_jacobian(p_c, self.camera_jacobians[name])


def pool_kinematics(motion: Motion, pool: TaskPool, names: list[str] | None = None) -> PoolKinematics:
    """Jacobians of the support and of the pool tasks ``names`` (default: all, in pool order) at every sample of
    ``motion`` (one pinocchio pass per sample, shared by all tasks)."""
    robot = pool.robot
    mask = robot.controlled_mask
    wanted = pool.names if names is None else [n for n in pool.names if n in names]
    tasks = {task.name: copy.copy(task) for task in pool.tasks if task.name in wanted}
    support = copy.copy(pool.support)
    data = robot.model.createData()
    conf0 = Configuration(robot, motion.configurations[0], data)
    initial: dict[str, object] = {}
    for name, task in tasks.items():
        if not isinstance(task, GazeTask):
            task.hold(conf0)
            initial[name] = task.get_target()
    support.hold(conf0)
    jac: dict[str, list[np.ndarray]] = {name: [] for name, t in tasks.items() if not isinstance(t, GazeTask)}
    gaze = {name: t for name, t in tasks.items() if isinstance(t, GazeTask)}
    rot: dict[str, list[np.ndarray]] = {name: [] for name in gaze}
    pos: dict[str, list[np.ndarray]] = {name: [] for name in gaze}
    cam: dict[str, list[np.ndarray]] = {name: [] for name in gaze}
    sup: list[np.ndarray] = []
    jac_tasks = [(tasks[name], rows) for name, rows in jac.items()]
    for q in motion.configurations:
        conf = Configuration(robot, q, data)
        for task, rows in jac_tasks:
            rows.append(task.compute_jacobian(conf))
        for name, task in gaze.items():
            placement = conf.frame_placement(task.frame_id)
            rot[name].append(placement.rotation.copy())  # views of the placement otherwise
            pos[name].append(placement.translation.copy())
            cam[name].append(conf.frame_jacobian(task.frame_id))
        sup.append(support.compute_jacobian(conf))
    stacked = {name: np.array(rows) * mask for name, rows in jac.items()}  # (T, k, nv), locked joints zeroed
    rot_t = {name: np.array(rows) for name, rows in rot.items()}
    pos_t = {name: np.array(rows) for name, rows in pos.items()}
    cam_t = {name: np.array(rows) * mask for name, rows in cam.items()}
    return PoolKinematics(tasks, initial, stacked, rot_t, pos_t, cam_t, np.array(sup) * mask)
