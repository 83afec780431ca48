"""The project's one exception tree.

Every failure a user can cause (a bad config file, a damaged bag, an unknown task name) is raised as a
subclass of :class:`TaskRecognitionError` whose message is one line saying what was wrong and where. Entry
points (CLI, nodes) catch this base class and print the message; they never show a traceback for it.
"""


class TaskRecognitionError(Exception):
    """Base class of every error this project raises on purpose."""


class ConfigError(TaskRecognitionError):
    """A configuration file (robot, task pool, scenarios, calibration, node parameters) is invalid."""


class ModelError(TaskRecognitionError):
    """The robot model cannot be loaded, or names a frame or joint it does not have."""


class TrajectoryError(TaskRecognitionError):
    """A joint trajectory is unusable (too short, non-monotonic stamps, missing joints, NaN)."""


class BagError(TaskRecognitionError):
    """A rosbag2 recording cannot be read or written."""


class SolverError(TaskRecognitionError):
    """A numerical solve (stack of tasks, IK, fit) failed in a way the caller must know about."""
