"""Task kinds, one per module, behind the one :class:`Task` interface."""

from .com_task import ComTask
from .gaze_task import GazeTarget, GazeTask
from .orientation_task import OrientationTask
from .placement_task import PlacementTask
from .position_task import PositionTask
from .relative_placement_task import RelativePlacementTask
from .task import Task

#: ``type:`` names of ``task_pool.yaml`` and the class implementing each, with the frame keys it needs.
TASK_TYPES: dict[str, tuple[type[Task], tuple[str, ...]]] = {
    "com": (ComTask, ()),
    "position": (PositionTask, ("frame",)),
    "placement": (PlacementTask, ("frame",)),
    "relative_placement": (RelativePlacementTask, ("frame", "reference_frame")),
    "orientation": (OrientationTask, ("frame",)),
    "gaze": (GazeTask, ("frame",)),
}

__all__ = [
    "TASK_TYPES",
    "ComTask",
    "GazeTarget",
    "GazeTask",
    "OrientationTask",
    "PlacementTask",
    "PositionTask",
    "RelativePlacementTask",
    "Task",
]
