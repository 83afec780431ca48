"""Messages ↔ core types for the nodes (rclpy message classes; the field-level conversions themselves live in
:mod:`task_recognition.messages`, shared with the rosbags side). No numerics beyond unpacking fields."""

from __future__ import annotations

import json
from typing import Any, Sequence

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Pose, PoseArray, PoseStamped
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState

from ..bag_format import WORLD_FRAME
from ..joint_state_cdr import CdrError, JointStateReader
from ..messages import ns_to_sec_nanosec, poses_to_array, set_pose, stamp_to_ns
from ..results import RecognitionResult, SegmentResult

WARN, OK = DiagnosticStatus.WARN, DiagnosticStatus.OK


# ------------------------------------------------------------------------------------------------ stamps
def ns_to_stamp(t_ns: int) -> Time:
    """Integer nanoseconds → ``builtin_interfaces/Time``."""
    sec, nanosec = ns_to_sec_nanosec(t_ns)
    return Time(sec=sec, nanosec=nanosec)


def header_stamp_ns(msg: Any) -> int:
    """Stamp of a message's header [ns]."""
    return stamp_to_ns(msg.header.stamp)


# --------------------------------------------------------------------------------------------- incoming
def joint_state_fields(raw: bytes, reader: JointStateReader) -> tuple[int, Sequence[str], Any]:
    """(stamp [ns], names, positions) of a serialized ``sensor_msgs/JointState``: read by ``reader``, or, in an
    encoding it does not read, by rclpy's deserialisation (which raises on bytes that are no JointState)."""
    try:
        return reader.read(raw)
    except CdrError:
        msg = deserialize_message(raw, JointState)
        return stamp_to_ns(msg.header.stamp), msg.name, msg.position


def pose_array_poses(msg: PoseArray) -> np.ndarray:
    """``geometry_msgs/PoseArray`` → (B, 7) ``[x, y, z, qx, qy, qz, qw]`` (NaN rows kept: occluded bodies)."""
    return poses_to_array(msg.poses)


# --------------------------------------------------------------------------------------------- outgoing
def joint_state_msg(stamp: Time, names: Sequence[str], positions, velocities=()) -> JointState:
    """``sensor_msgs/JointState`` of one sample."""
    msg = JointState()
    msg.header.stamp = stamp
    msg.name = list(names)
    msg.position = [float(x) for x in positions]
    msg.velocity = [float(x) for x in velocities]
    return msg


def pose_stamped_msg(stamp: Time, xyzquat, frame_id: str = WORLD_FRAME) -> PoseStamped:
    """``geometry_msgs/PoseStamped`` from ``[x, y, z, qx, qy, qz, qw]``."""
    msg = PoseStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    set_pose(msg.pose, xyzquat)
    return msg


def pose_array_msg(stamp: Time, poses: np.ndarray, frame_id: str) -> PoseArray:
    """``geometry_msgs/PoseArray`` from poses (B, 7) ``[x, y, z, qx, qy, qz, qw]`` (NaN rows kept)."""
    msg = PoseArray()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.poses = [set_pose(Pose(), row) for row in poses]
    return msg


# ------------------------------------------------------------------------------------------ diagnostics
def _number(value: float | None) -> str:
    return "null" if value is None else repr(float(value))


def result_flagged(result: RecognitionResult) -> bool:
    """Whether a result must be read with care: the pool did not explain the motion, another task set explains it
    as well (ambiguous), or it carries warnings."""
    return (not result.confident) or bool(result.warnings)


def result_to_diagnostics(result: RecognitionResult, stamp: Time, hardware_id: str) -> DiagnosticArray:
    """A :class:`RecognitionResult` as ``diagnostic_msgs/DiagnosticArray``: one status per detected task.

    Status name = task name; key/values ``order``, ``score``, ``gain`` (``null`` for a hold task), ``hold``,
    ``target`` (JSON list) and ``subsumes`` (comma-separated). Level OK, or WARN for every task of a result
    that is flagged (:func:`result_flagged`; the status message then says why).
    """
    array = DiagnosticArray()
    array.header.stamp = stamp
    flagged = result_flagged(result)
    caveat = "; " + result_caveat(result) if flagged else ""
    for task in result.tasks:
        status = DiagnosticStatus(level=WARN if flagged else OK, name=task.name, hardware_id=hardware_id,
                                  message=f"detected #{task.order}" + (" (hold)" if task.hold else "") + caveat)
        status.values = [
            KeyValue(key="order", value=str(task.order)),
            KeyValue(key="score", value=_number(task.score)),
            KeyValue(key="gain", value=_number(task.gain)),
            KeyValue(key="hold", value="true" if task.hold else "false"),
            KeyValue(key="target", value=json.dumps([float(v) for v in task.target])),
            KeyValue(key="subsumes", value=",".join(task.subsumes)),
        ]
        array.status.append(status)
    return array


def result_caveat(result: RecognitionResult) -> str:
    """One line: why a flagged result must be read with care."""
    parts = []
    if not result.explained:
        parts.append(f"motion not explained by the pool ({result.unexplained_share:.0%} left)")
    if result.ambiguous and not any(line.startswith("ambiguous") for line in result.warnings):
        parts.append("ambiguous: another task set explains the motion as well")
    parts += list(result.warnings)
    return "; ".join(parts)


def status_array(stamp: Time, level: bytes, name: str, message: str, hardware_id: str,
                 values: dict[str, Any] | None = None) -> DiagnosticArray:
    """A ``DiagnosticArray`` of one status (for ``/diagnostics``)."""
    status = DiagnosticStatus(level=level, name=name, message=message, hardware_id=hardware_id)
    status.values = [KeyValue(key=str(k), value=str(v)) for k, v in (values or {}).items()]
    array = DiagnosticArray()
    array.header.stamp = stamp
    array.status.append(status)
    return array


def diagnostics_to_names(msg: DiagnosticArray) -> list[str]:
    """Detected task names of a ``~/detected_tasks`` message, in detection order."""
    def order(status) -> int:
        values = {kv.key: kv.value for kv in status.values}
        return int(values.get("order", "0") or 0)

    return [status.name for status in sorted(msg.status, key=order)]


def ground_truth_names(text: str) -> tuple[str, list[str]]:
    """(scenario id, task names) of a ``ground_truth`` JSON string; ("", []) if it cannot be read."""
    try:
        doc = json.loads(text)
        return str(doc.get("scenario", "")), [str(task["name"]) for task in doc.get("tasks", [])]
    except (ValueError, TypeError, KeyError, AttributeError):
        return "", []


def segment_arrays(result: RecognitionResult, first_stamp_s: float, hardware_id: str,
                   last_ns: int | None = None) -> list[DiagnosticArray]:
    """The ``~/segments`` messages of ``result`` (one per constant stack, see the module docstring) for a motion
    whose first sample is stamped ``first_stamp_s`` [s] and last ``last_ns`` (the last stack's stamp, if known)."""
    segments = result.segments or [SegmentResult(0.0, result.duration_s, result)]
    arrays = []
    for index, segment in enumerate(segments, start=1):
        end_ns = int(round((first_stamp_s + segment.end_s) * 1e9))
        if index == len(segments) and last_ns is not None:
            end_ns = last_ns
        array = result_to_diagnostics(segment.result, ns_to_stamp(end_ns), hardware_id)
        flagged = result_flagged(segment.result)
        head = DiagnosticStatus(level=WARN if flagged else OK, name="segment", hardware_id=hardware_id,
                                message=f"stack {index} of {len(segments)}: {segment.start_s:.3f}-{segment.end_s:.3f} s, "
                                        f"{', '.join(segment.result.names) or no_task(segment.result)}"
                                        + (f" [{result_caveat(segment.result)}]" if flagged else ""))
        head.values = [KeyValue(key=key, value=value) for key, value in (
            ("index", str(index)), ("count", str(len(segments))),
            ("start_s", repr(segment.start_s)), ("end_s", repr(segment.end_s)),
            ("start_stamp_s", repr(first_stamp_s + segment.start_s)), ("end_stamp_s", repr(first_stamp_s + segment.end_s)),
            ("explained", "true" if segment.result.explained else "false"),
            ("at_rest", "true" if segment.result.at_rest else "false"))]
        array.status.insert(0, head)
        arrays.append(array)
    return arrays


def no_task(result: RecognitionResult) -> str:
    """What a result without tasks says instead of their names."""
    return "no task (at rest)" if result.at_rest else "no task"
