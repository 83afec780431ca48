"""rosbag2 bags written by this project (rosbags' rosbag2 writer, with the ``mcap`` library's CRC-writing mcap
storage): byte-identical when written twice from the same data, every chunk, the data section and the summary
with a CRC, each topic with the QoS it is offered with, ``ros_distro: jazzy`` (see :mod:`task_recognition.bag`)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import numpy as np

from .bag_format import (BASE_POSE_TOPIC, CHUNK_SIZE, GROUND_TRUTH_TOPIC, JOINT_STATE_TYPE, JOINT_STATES_TOPIC,
                         POSE_STAMPED_TYPE, ROS_DISTRO, STORAGES, STRING_TYPE, WORLD_FRAME, absolute_topic, header,
                         typestore)
from .errors import BagError
from .trajectory import JointTrajectory


def offered_qos(topic: str) -> list[Any]:
    """The QoS a topic is recorded with: reliable, keep-last; ``ground_truth`` topics transient_local (depth 1),
    the streams volatile (depth 1000), as the nodes publish them."""
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

    infinite = QosTime(9223372036, 854775807)  # rosbag2's "default" (infinite) deadline, lifespan and lease
    latched = topic.rstrip("/").split("/")[-1] == "ground_truth"
    return [Qos(QosHistory.KEEP_LAST, 1 if latched else 1000, QosReliability.RELIABLE,
                QosDurability.TRANSIENT_LOCAL if latched else QosDurability.VOLATILE, infinite, infinite,
                QosLiveliness.AUTOMATIC, infinite, False)]


class _CrcMcapStorage:
    """A rosbags storage writer (its ``StorageWriter`` protocol) whose ``.mcap`` is written by the ``mcap`` library,
    with chunk, data and summary CRCs, and the ``rosbag2`` metadata record that ``ros2 bag`` writes."""

    def __init__(self, path: Path, compression: Any) -> None:
        from importlib.metadata import version

        from mcap.writer import CompressionType, Writer

        self.path = path / f"{path.name}.mcap"
        self._file = self.path.open("xb")
        self._mcap = Writer(self._file, chunk_size=CHUNK_SIZE, compression=CompressionType.NONE, enable_crcs=True,
                            enable_data_crcs=True)
        self._mcap.start(profile="ros2", library=f"task_recognition, mcap {version('mcap')}")
        self._schemas: dict[str, int] = {}
        self._channels: dict[int, int] = {}

    def add_msgtype(self, connection: Any) -> None:
        from rosbags.interfaces import MessageDefinitionFormat

        encoding = "ros2msg" if connection.msgdef.format == MessageDefinitionFormat.MSG else "ros2idl"
        self._schemas[connection.msgtype] = self._mcap.register_schema(
            connection.msgtype, encoding, connection.msgdef.data.encode())

    def add_connection(self, connection: Any, offered_qos_profiles: str) -> None:
        self._channels[connection.id] = self._mcap.register_channel(
            connection.topic, connection.ext.serialization_format, self._schemas[connection.msgtype],
            {"offered_qos_profiles": offered_qos_profiles})

    def write(self, connection: Any, timestamp: int, data: bytes | memoryview) -> None:
        self._mcap.add_message(self._channels[connection.id], log_time=timestamp, data=bytes(data),
                               publish_time=timestamp)

    def close(self, version: int, metadata: str) -> None:
        self._mcap.add_metadata("rosbag2", {"serialized_metadata": _with_distro(metadata), "ros_distro": ROS_DISTRO})
        self._mcap.finish()
        self._file.close()

    def abort(self) -> None:
        self._file.close()


def _with_distro(metadata_yaml: str) -> str:
    """rosbags writes ``ros_distro: rosbags`` into the bag's metadata; the messages are Jazzy's."""
    return metadata_yaml.replace("ros_distro: rosbags", f"ros_distro: {ROS_DISTRO}")


def _writer_class():
    """rosbags' rosbag2 Writer with the CRC-writing mcap storage."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    class CrcWriter(Writer):
        STORAGE_PLUGINS = {**Writer.STORAGE_PLUGINS, StoragePlugin.MCAP: _CrcMcapStorage}

    return CrcWriter


class BagWriter:
    """Write a rosbag2 bag at ``path`` (a directory that must not exist yet; ``overwrite`` removes it first).

    Use as a context manager::

        with BagWriter(path) as bag:
            bag.write_joint_states(t_ns, names, positions, velocities)
            bag.write_base_pose(t_ns, xyzquat)
            bag.write_ground_truth(t_ns, {"scenario": "2a", "tasks": [...]})
    """

    def __init__(self, path: str | Path, storage: str = "mcap", overwrite: bool = False) -> None:
        self.path = Path(path)
        if storage not in STORAGES:
            msg = f"bag {self.path}: unknown storage {storage!r} (use one of {', '.join(STORAGES)})"
            raise BagError(msg)
        self.storage = storage
        self.overwrite = overwrite
        self._writer = None
        self._connections: dict[str, Any] = {}

    def __enter__(self) -> "BagWriter":
        from rosbags.rosbag2 import StoragePlugin

        if self.path.exists():
            if not self.overwrite:
                msg = f"bag {self.path}: already exists (choose another path or overwrite it)"
                raise BagError(msg)
            shutil.rmtree(self.path) if self.path.is_dir() else self.path.unlink()
        plugin = StoragePlugin.MCAP if self.storage == "mcap" else StoragePlugin.SQLITE3
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._writer = _writer_class()(self.path, version=9, storage_plugin=plugin)
            self._writer.open()
        except Exception as err:  # rosbags raises WriterError, OSError, ...
            msg = f"bag {self.path}: cannot create ({err})"
            raise BagError(msg) from err
        return self

    def __exit__(self, *exc: object) -> None:
        if self._writer is not None:
            try:
                self._writer.close()
                meta = self.path / "metadata.yaml"
                meta.write_text(_with_distro(meta.read_text()))
            except Exception as err:
                msg = f"bag {self.path}: cannot finish writing ({err})"
                raise BagError(msg) from err
            finally:
                self._writer = None

    def write(self, topic: str, msgtype: str, t_ns: int, msg: Any) -> None:
        """Write message ``msg`` (a rosbags typestore message of ``msgtype``) on ``topic`` at time ``t_ns``."""
        if self._writer is None:
            msg_ = f"bag {self.path}: write outside of 'with BagWriter(...)'"
            raise BagError(msg_)
        topic = absolute_topic(topic)
        ts = typestore()
        try:
            conn = self._connections.get(topic)
            if conn is None:
                conn = self._writer.add_connection(topic, msgtype, typestore=ts, offered_qos_profiles=offered_qos(topic))
                self._connections[topic] = conn
            elif conn.msgtype != msgtype:
                msg_ = f"bag {self.path}: topic {topic} already has type {conn.msgtype}, not {msgtype}"
                raise BagError(msg_)
            self._writer.write(conn, int(t_ns), ts.serialize_cdr(msg, msgtype))
        except BagError:
            raise
        except Exception as err:
            msg_ = f"bag {self.path}: cannot write {msgtype} on {topic} ({err})"
            raise BagError(msg_) from err

    def write_joint_states(
        self, t_ns: int, names: list[str], positions: np.ndarray, velocities: np.ndarray | None = None,
        topic: str = JOINT_STATES_TOPIC,
    ) -> None:
        """One ``JointState`` stamped ``t_ns``: positions [rad] and optional velocities [rad/s] by name."""
        message = typestore().types[JOINT_STATE_TYPE](
            header=header(t_ns),
            name=list(names),
            position=np.asarray(positions, dtype=np.float64).reshape(-1),
            velocity=np.asarray(velocities if velocities is not None else [], dtype=np.float64).reshape(-1),
            effort=np.zeros(0, dtype=np.float64),
        )
        self.write(topic, JOINT_STATE_TYPE, t_ns, message)

    def write_base_pose(self, t_ns: int, xyzquat: np.ndarray, frame_id: str = WORLD_FRAME, topic: str = BASE_POSE_TOPIC) -> None:
        """One ``PoseStamped`` of the base: ``[x, y, z, qx, qy, qz, qw]`` in ``frame_id``."""
        self.write(topic, POSE_STAMPED_TYPE, t_ns, pose_stamped(t_ns, xyzquat, frame_id))

    def write_ground_truth(self, t_ns: int, ground_truth: dict[str, Any], topic: str = GROUND_TRUTH_TOPIC) -> None:
        """The executed task set as JSON in a ``std_msgs/String``."""
        text = json.dumps(ground_truth, sort_keys=True)
        self.write(topic, STRING_TYPE, t_ns, typestore().types[STRING_TYPE](data=text))

    def write_trajectory(self, trajectory: JointTrajectory, t0_ns: int, velocities: np.ndarray | None = None) -> None:
        """Every sample of ``trajectory`` (stamps ``t0_ns + times_s``) on joint_states (and base_pose if any)."""
        for k, t_ns in enumerate(stamps_ns(trajectory.times_s, t0_ns)):
            self.write_joint_states(t_ns, trajectory.joint_names, trajectory.positions[k],
                                    None if velocities is None else velocities[k])
            if trajectory.base_poses is not None:
                self.write_base_pose(t_ns, trajectory.base_poses[k])


def stamps_ns(times_s: np.ndarray, t0_ns: int) -> list[int]:
    """Integer stamps [ns] ``t0_ns + round(times_s · 1e9)``."""
    return [int(t0_ns) + int(round(float(t) * 1e9)) for t in np.asarray(times_s).reshape(-1)]


def pose_stamped(t_ns: int, xyzquat: np.ndarray, frame_id: str = WORLD_FRAME) -> Any:
    """A rosbags ``geometry_msgs/msg/PoseStamped`` from ``[x, y, z, qx, qy, qz, qw]``."""
    types = typestore().types
    x, y, z, qx, qy, qz, qw = (float(v) for v in np.asarray(xyzquat, dtype=float).reshape(7))
    pose = types["geometry_msgs/msg/Pose"](
        position=types["geometry_msgs/msg/Point"](x=x, y=y, z=z),
        orientation=types["geometry_msgs/msg/Quaternion"](x=qx, y=qy, z=qz, w=qw),
    )
    return types[POSE_STAMPED_TYPE](header=header(t_ns, frame_id), pose=pose)
