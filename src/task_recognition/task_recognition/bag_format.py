"""What the bags of this project hold: topic names and types, the type store of ROS 2 Jazzy (rosbags), headers
and topic records; shared by the writer (:mod:`~task_recognition.bag_writer`), the reader
(:mod:`~task_recognition.bag`) and the salvage of damaged bags (:mod:`~task_recognition.bag_salvage`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from .messages import ns_to_sec_nanosec

JOINT_STATES_TOPIC = "/joint_states"
BASE_POSE_TOPIC = "/base_pose"
GROUND_TRUTH_TOPIC = "/ground_truth"
JOINT_STATE_TYPE = "sensor_msgs/msg/JointState"
POSE_STAMPED_TYPE = "geometry_msgs/msg/PoseStamped"
STRING_TYPE = "std_msgs/msg/String"
STORAGES = ("mcap", "sqlite3")
WORLD_FRAME = "world"
ROS_DISTRO = "jazzy"
CHUNK_SIZE = 256 * 1024  # [bytes] mcap chunk (~1 s of a 200 Hz Talos recording): the unit a CRC protects


def typestore():
    """The rosbags type store of ROS 2 Jazzy messages (cached)."""
    global _TYPESTORE
    if _TYPESTORE is None:
        from rosbags.typesys import Stores, get_typestore

        _TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
    return _TYPESTORE


_TYPESTORE = None


def header(t_ns: int, frame_id: str = "") -> Any:
    """A rosbags ``std_msgs/msg/Header`` stamped ``t_ns`` [ns]."""
    types = typestore().types
    sec, nanosec = ns_to_sec_nanosec(t_ns)
    return types["std_msgs/msg/Header"](stamp=types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec),
                                        frame_id=frame_id)


def absolute_topic(topic: str) -> str:
    return topic if topic.startswith("/") else f"/{topic}"


def describe_error(err: BaseException) -> str:
    """``Type: first line`` of an exception (for one-line errors)."""
    text = str(err).strip().splitlines()
    return f"{type(err).__name__}: {text[0]}" if text else type(err).__name__


@dataclass(frozen=True)
class TopicInfo:
    """A topic of a bag: name, message type and message count."""

    name: str
    msgtype: str
    count: int
