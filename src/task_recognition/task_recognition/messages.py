"""Field-level conversions of ROS messages, for rclpy and rosbags messages alike (duck-typed, no ROS import).

The one home of: stamps ↔ integer nanoseconds, ``geometry_msgs/Pose`` ↔ ``[x, y, z, qx, qy, qz, qw]``, pose
lists (``PoseArray.poses``) ↔ arrays (B, 7). Message *construction* lives with the library that owns the
types: :mod:`task_recognition.bag` (rosbags) and :mod:`task_recognition.nodes.conversions` (rclpy).
"""

from __future__ import annotations

from typing import Any, Iterable

import numpy as np

NS_PER_S = 1_000_000_000


def stamp_to_ns(stamp: Any) -> int:
    """``builtin_interfaces/Time`` (``sec``, ``nanosec``) → integer nanoseconds (exact, whatever the epoch)."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def ns_to_sec_nanosec(t_ns: int) -> tuple[int, int]:
    """Integer nanoseconds → (``sec``, ``nanosec``) of a ``builtin_interfaces/Time`` (nanosec in [0, 1e9))."""
    t_ns = int(t_ns)
    return t_ns // NS_PER_S, t_ns % NS_PER_S


def pose_to_xyzquat(pose: Any) -> np.ndarray:
    """``[x, y, z, qx, qy, qz, qw]`` of a ``geometry_msgs/Pose``."""
    p, o = pose.position, pose.orientation
    return np.array([p.x, p.y, p.z, o.x, o.y, o.z, o.w], dtype=float)


def set_pose(pose: Any, xyzquat: Iterable[float]) -> Any:
    """Write ``[x, y, z, qx, qy, qz, qw]`` into the fields of a ``geometry_msgs/Pose``; returns it."""
    p, o = pose.position, pose.orientation
    p.x, p.y, p.z, o.x, o.y, o.z, o.w = (float(v) for v in np.asarray(list(xyzquat), dtype=float).reshape(7))
    return pose


def poses_to_array(poses: Iterable[Any]) -> np.ndarray:
    """A sequence of ``geometry_msgs/Pose`` (e.g. ``PoseArray.poses``) → (B, 7) ``[x, y, z, qx, qy, qz, qw]``."""
    rows = [pose_to_xyzquat(pose) for pose in poses]
    return np.array(rows, dtype=float).reshape(len(rows), 7)
