"""What the detected tasks look like in 3D: typed marker descriptions of a result (no ROS, no viewer).

:func:`result_markers` turns a :class:`RecognitionResult` and its pool into :class:`Marker` objects that use
RViz's conventions (a pose, a scale, a colour, one kind of primitive): the HTML report draws them with
meshcat, ``task_recognition.nodes.markers`` converts them to ``visualization_msgs/MarkerArray``.

What each task kind draws (targets as fitted by eq. 8; a *hold* task at its initial value):

- ``com``, ``position`` (grab): a sphere at the target point;
- ``placement`` (screw, head): the target frame (axes) and a small sphere at its origin;
- ``relative_placement`` (two feet): the target frame of ``frame`` relative to ``reference_frame``'s current
  placement;
- ``orientation`` (chest): the target orientation drawn at the frame's current position;
- ``gaze``: a sphere at the gazed point and an arrow (the gaze ray) from the camera frame to it;
- the pool's support frame: a flat box (the support foot), in a neutral colour.

Markers that depend on the robot's configuration (gaze ray, support foot, chest and two-feet frames) are
computed at the :class:`Configuration` passed in: the last sample of the motion for the RViz markers, every
animation frame for the page.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import numpy as np
import pinocchio as pin

from .configuration import Configuration
from .palette import SUPPORT_COLOUR, task_colours
from .pool import TaskPool
from .results import DetectedTask, RecognitionResult

POINT_DIAMETER = 0.05  # [m] sphere of a point target (grab, CoM, gazed point)
FRAME_AXIS_LENGTH = 0.12  # [m] axes of a frame target
FRAME_ORIGIN_DIAMETER = 0.025  # [m] sphere at the origin of a frame target
RAY_WIDTH = 0.01  # [m] shaft diameter of the gaze ray
SUPPORT_FOOT_SIZE = (0.20, 0.12, 0.006)  # [m] nominal sole outline drawn under the support frame
ALPHA = 0.85


class MarkerKind(str, Enum):
    """Primitive of a marker (RViz's types; FRAME is drawn as three axes)."""

    SPHERE = "sphere"  # unit sphere scaled by ``scale`` (diameters)
    CUBE = "cube"  # box of size ``scale``
    ARROW = "arrow"  # along the pose's +x, ``scale`` = (length, shaft diameter, head diameter)
    FRAME = "frame"  # axes x, y, z (red, green, blue) of length ``scale[0]``


@dataclass(frozen=True)
class Marker:
    """One drawn primitive, in the world frame.

    Attributes:
        task: pool task it belongs to (``support`` for the support foot); the namespace of the marker.
        index: index among the markers of this task (a stable marker id).
        kind: the primitive.
        position: (3,) [m] in the world.
        orientation: (4,) unit quaternion ``[x, y, z, w]``.
        scale: (3,) [m], see :class:`MarkerKind`.
        colour: RGBA in [0, 1].
        label: short text describing the task's parameters (for legends and text markers).
    """

    task: str
    index: int
    kind: MarkerKind
    position: tuple[float, float, float]
    orientation: tuple[float, float, float, float]
    scale: tuple[float, float, float]
    colour: tuple[float, float, float, float]
    label: str = ""

    @property
    def key(self) -> str:
        """Unique name of the marker within one result: ``<task>/<index>``."""
        return f"{self.task}/{self.index}"


def task_label(task: DetectedTask) -> str:
    """``right_grab λ=2.21`` or ``com (hold)``."""
    return f"{task.name} (hold)" if task.hold or task.gain is None else f"{task.name} λ={task.gain:.3g}"


def _quat(rotation: np.ndarray) -> tuple[float, float, float, float]:
    x, y, z, w = pin.Quaternion(np.asarray(rotation)).normalized().coeffs()
    return (float(x), float(y), float(z), float(w))


def _vec(values: np.ndarray) -> tuple[float, float, float]:
    return (float(values[0]), float(values[1]), float(values[2]))


IDENTITY = (0.0, 0.0, 0.0, 1.0)


def _sphere(task: str, index: int, point: np.ndarray, diameter: float, rgba, label: str) -> Marker:
    return Marker(task, index, MarkerKind.SPHERE, _vec(point), IDENTITY, (diameter,) * 3, rgba, label)


def _frame(task: str, index: int, placement: pin.SE3, rgba, label: str) -> list[Marker]:
    axes = Marker(task, index, MarkerKind.FRAME, _vec(placement.translation), _quat(placement.rotation), (FRAME_AXIS_LENGTH,) * 3, rgba, label)
    return [axes, _sphere(task, index + 1, placement.translation, FRAME_ORIGIN_DIAMETER, rgba, label)]


def _arrow(task: str, index: int, start: np.ndarray, end: np.ndarray, rgba, label: str) -> Marker | None:
    direction = np.asarray(end, dtype=float) - np.asarray(start, dtype=float)
    length = float(np.linalg.norm(direction))
    if length < 1e-9:
        return None
    rotation = pin.Quaternion.FromTwoVectors(np.array([1.0, 0.0, 0.0]), direction / length).toRotationMatrix()
    return Marker(task, index, MarkerKind.ARROW, _vec(start), _quat(rotation), (length, RAY_WIDTH, 2.0 * RAY_WIDTH), rgba, label)


def task_markers(task: DetectedTask, pool: TaskPool, conf: Configuration, rgb: tuple[float, float, float]) -> list[Marker]:
    """Markers of one detected task at configuration ``conf`` (empty for a task kind without a drawing)."""
    pool_task = pool[task.name]
    rgba = (*rgb, ALPHA)
    label = task_label(task)
    kind = pool_task.kind
    target = pool_task.target_from_list(task.target)
    if kind in ("com", "position"):
        return [_sphere(task.name, 0, np.asarray(target), POINT_DIAMETER, rgba, label)]
    if kind == "placement":
        return _frame(task.name, 0, target, rgba, label)
    if kind == "relative_placement":
        return _frame(task.name, 0, conf.frame_placement(pool_task.reference_id) * target, rgba, label)
    if kind == "orientation":
        return _frame(task.name, 0, pin.SE3(target, conf.frame_placement(pool_task.frame_id).translation), rgba, label)
    if kind == "gaze":
        point = np.asarray(task.gazed_point if task.gazed_point is not None else target.point, dtype=float)
        markers = [_sphere(task.name, 0, point, POINT_DIAMETER, rgba, label)]
        ray = _arrow(task.name, 1, conf.frame_placement(pool_task.frame_id).translation, point, rgba, label)
        return markers + ([ray] if ray is not None else [])
    return []


def support_marker(pool: TaskPool, conf: Configuration) -> Marker:
    """The support foot: a flat box under the pool's support frame (a nominal sole outline)."""
    placement = conf.frame_placement(pool.support.frame_id)
    below = placement.rotation @ np.array([0.0, 0.0, -SUPPORT_FOOT_SIZE[2] / 2.0])
    frame_name = getattr(pool.support, "frame", pool.support.name)
    return Marker(
        "support", 0, MarkerKind.CUBE, _vec(placement.translation + below), _quat(placement.rotation), SUPPORT_FOOT_SIZE,
        (*SUPPORT_COLOUR, 0.6), f"support ({frame_name})",
    )


def result_markers(result: RecognitionResult, pool: TaskPool, conf: Configuration) -> list[Marker]:
    """Every marker of ``result`` at configuration ``conf``: the support foot, then each detected task's."""
    colours = task_colours(pool.names)
    markers = [support_marker(pool, conf)]
    for task in result.tasks:
        markers += task_markers(task, pool, conf, colours[task.name])
    return markers
