"""rosbag2 recordings of robot motions, written and read with rosbags (no ROS installation needed).

Topics (absolute names in bags):

* ``/joint_states`` — ``sensor_msgs/msg/JointState``: actuated joints by name, position [rad], velocity [rad/s];
* ``/base_pose`` — ``geometry_msgs/msg/PoseStamped``: the free-flyer placement in ``world``;
* ``/ground_truth`` — ``std_msgs/msg/String``: JSON of the executed task set (simulated motions only);
* any other topic through :meth:`BagWriter.write` (e.g. ``/mocap/bodies``, ``geometry_msgs/msg/PoseArray``).

Sample times come from the header stamps, which are also the bag's record times, so that a bag written twice
from the same data is byte-identical (mcap default; sqlite3 on request). Every failure to read or write is a
one-line :class:`~task_recognition.errors.BagError` naming the bag and what is wrong.
"""

from __future__ import annotations

import json
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from .errors import BagError, TaskRecognitionError
from .trajectory import JointTrajectory

JOINT_STATES_TOPIC = "/joint_states"
BASE_POSE_TOPIC = "/base_pose"
GROUND_TRUTH_TOPIC = "/ground_truth"
JOINT_STATE_TYPE = "sensor_msgs/msg/JointState"
POSE_STAMPED_TYPE = "geometry_msgs/msg/PoseStamped"
STRING_TYPE = "std_msgs/msg/String"
STORAGES = ("mcap", "sqlite3")
WORLD_FRAME = "world"


def typestore():
    """The rosbags type store of ROS 2 Jazzy messages (cached)."""
    global _TYPESTORE
    if _TYPESTORE is None:
        from rosbags.typesys import Stores, get_typestore

        _TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
    return _TYPESTORE


_TYPESTORE = None


def _stamp(t_ns: int):
    ts = typestore()
    t_ns = int(t_ns)
    return ts.types["builtin_interfaces/msg/Time"](sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000)


def _header(t_ns: int, frame_id: str = ""):
    return typestore().types["std_msgs/msg/Header"](stamp=_stamp(t_ns), frame_id=frame_id)


def _stamp_ns(header: Any) -> int:
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def _absolute(topic: str) -> str:
    return topic if topic.startswith("/") else f"/{topic}"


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
        from rosbags.rosbag2 import StoragePlugin, Writer

        if self.path.exists():
            if not self.overwrite:
                msg = f"bag {self.path}: already exists (choose another path or overwrite it)"
                raise BagError(msg)
            shutil.rmtree(self.path) if self.path.is_dir() else self.path.unlink()
        plugin = StoragePlugin.MCAP if self.storage == "mcap" else StoragePlugin.SQLITE3
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._writer = Writer(self.path, version=9, storage_plugin=plugin)
            self._writer.open()
        except Exception as err:  # rosbags raises WriterError, OSError, ...
            msg = f"bag {self.path}: cannot create ({err})"
            raise BagError(msg) from err
        return self

    def __exit__(self, *exc: object) -> None:
        if self._writer is not None:
            try:
                self._writer.close()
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
        topic = _absolute(topic)
        ts = typestore()
        try:
            conn = self._connections.get(topic)
            if conn is None:
                conn = self._writer.add_connection(topic, msgtype, typestore=ts)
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
            header=_header(t_ns),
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
    return types[POSE_STAMPED_TYPE](header=_header(t_ns, frame_id), pose=pose)


def pose_to_xyzquat(pose: Any) -> np.ndarray:
    """``[x, y, z, qx, qy, qz, qw]`` of a ``geometry_msgs/Pose`` (rosbags or rclpy message)."""
    p, o = pose.position, pose.orientation
    return np.array([p.x, p.y, p.z, o.x, o.y, o.z, o.w], dtype=float)


# ------------------------------------------------------------------------------------------- reading


@dataclass(frozen=True)
class TopicInfo:
    """A topic of a bag: name, message type and message count."""

    name: str
    msgtype: str
    count: int


class _Reader:
    """AnyReader on one bag with every rosbags failure turned into a one-line BagError."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._reader = None

    def __enter__(self):
        from rosbags.highlevel import AnyReader

        if not self.path.exists():
            msg = f"bag {self.path}: no such file or directory"
            raise BagError(msg)
        if self.path.is_dir() and not (self.path / "metadata.yaml").is_file():
            msg = f"bag {self.path}: not a rosbag2 bag (no metadata.yaml)"
            raise BagError(msg)
        try:
            self._reader = AnyReader([self.path], default_typestore=typestore())
            self._reader.open()
        except Exception as err:  # ReaderError, FileNotFoundError, TypeError, OverflowError, ... (damage)
            self._reader = None
            msg = f"bag {self.path}: cannot open ({_describe(err)})"
            raise BagError(msg) from err
        return self

    def __exit__(self, *exc: object) -> None:
        if self._reader is not None:
            try:
                self._reader.close()
            except Exception:  # closing a damaged bag may fail again; the first error was already raised
                pass

    def topics(self) -> list[TopicInfo]:
        counts: dict[str, int] = {}
        types: dict[str, str] = {}
        for conn in self._reader.connections:
            counts[conn.topic] = counts.get(conn.topic, 0) + int(conn.msgcount)
            types[conn.topic] = conn.msgtype
        return [TopicInfo(name, types[name], counts[name]) for name in sorted(counts)]

    def messages(self, topic: str, required: bool = True) -> Iterator[tuple[int, Any]]:
        """``(record time [ns], deserialized message)`` of ``topic`` in record order."""
        topic = _absolute(topic)
        connections = [c for c in self._reader.connections if c.topic == topic]
        if not connections:
            if required:
                have = ", ".join(t.name for t in self.topics()) or "none"
                msg = f"bag {self.path}: no topic {topic} (topics: {have})"
                raise BagError(msg)
            return
        try:
            for conn, t_ns, raw in self._reader.messages(connections=connections):
                yield t_ns, self._reader.deserialize(raw, conn.msgtype)
        except BagError:
            raise
        except Exception as err:
            msg = f"bag {self.path}: cannot read {topic} ({_describe(err)})"
            raise BagError(msg) from err

    def raw_messages(self, topics: list[str] | None = None) -> Iterator[tuple[str, str, int, bytes]]:
        """``(topic, type, record time [ns], CDR bytes)`` of ``topics`` (all if None), in record order.

        The bytes are the recorded serialisation, as ``rclpy`` publishes them (``Publisher.publish(bytes)``).
        """
        wanted = None if topics is None else {_absolute(t) for t in topics}
        connections = [c for c in self._reader.connections if wanted is None or c.topic in wanted]
        if not connections:
            return
        try:
            for conn, t_ns, raw in self._reader.messages(connections=connections):
                yield conn.topic, conn.msgtype, int(t_ns), bytes(raw)
        except Exception as err:
            msg = f"bag {self.path}: cannot read messages ({_describe(err)})"
            raise BagError(msg) from err

    def time_range_ns(self) -> tuple[int, int]:
        """First and last record times of the bag [ns]."""
        return int(self._reader.start_time), int(self._reader.end_time)


def _describe(err: BaseException) -> str:
    text = str(err).strip().splitlines()
    return f"{type(err).__name__}: {text[0]}" if text else type(err).__name__


def open_bag(path: str | Path) -> _Reader:
    """A context manager giving ``.topics()`` and ``.messages(topic)`` of the bag at ``path``."""
    return _Reader(path)


def list_topics(path: str | Path) -> list[TopicInfo]:
    """Topics of the bag at ``path`` with their types and message counts."""
    with _Reader(path) as reader:
        return reader.topics()


def read_messages(path: str | Path, topic: str) -> list[tuple[int, Any]]:
    """Every ``(record time [ns], message)`` of ``topic`` (generic access, e.g. ``/mocap/bodies``)."""
    with _Reader(path) as reader:
        return list(reader.messages(topic))


def read_ground_truth(path: str | Path, topic: str = GROUND_TRUTH_TOPIC) -> dict[str, Any] | None:
    """The JSON ground truth of a simulated motion (last message of ``topic``), or None if the bag has none."""
    with _Reader(path) as reader:
        last = None
        for _, message in reader.messages(topic, required=False):
            last = message
    if last is None:
        return None
    try:
        doc = json.loads(last.data)
    except ValueError as err:
        msg = f"bag {path}: {_absolute(topic)} does not hold JSON ({err})"
        raise BagError(msg) from err
    if not isinstance(doc, dict):
        msg = f"bag {path}: {_absolute(topic)} holds {type(doc).__name__}, expected a JSON object"
        raise BagError(msg)
    return doc


def read_trajectory(
    path: str | Path, topic: str = JOINT_STATES_TOPIC, base_topic: str | None = BASE_POSE_TOPIC
) -> JointTrajectory:
    """The joint trajectory of a bag: header stamps, positions by name, base poses matched per stamp.

    ``times_s`` are the header stamps relative to the first one (the first sample is at 0 s).

    Joint names may come in any order in each message (they are re-ordered to the first message's). Base poses
    are used when ``base_topic`` is present and has a pose for every joint-state stamp; otherwise the
    trajectory has none (the support foot then defines the base, see :func:`~task_recognition.trajectory.to_configurations`).
    """
    path = Path(path)
    with _Reader(path) as reader:
        joint_msgs = list(reader.messages(topic))
        base_msgs = list(reader.messages(base_topic, required=False)) if base_topic else []
    if not joint_msgs:
        msg = f"bag {path}: topic {_absolute(topic)} has no messages"
        raise BagError(msg)
    names = [str(n) for n in joint_msgs[0][1].name]
    stamps = np.zeros(len(joint_msgs), dtype=np.int64)
    positions = np.zeros((len(joint_msgs), len(names)))
    for k, (_, message) in enumerate(joint_msgs):
        stamps[k] = _stamp_ns(message.header)
        row = dict(zip((str(n) for n in message.name), np.asarray(message.position, dtype=float)))
        if len(message.position) != len(message.name) or any(n not in row for n in names):
            msg = f"bag {path}: {_absolute(topic)} message {k} does not carry positions of the same joints as the first"
            raise BagError(msg)
        positions[k] = [row[n] for n in names]
    base = None
    if base_msgs:
        by_stamp = {_stamp_ns(m.header): pose_to_xyzquat(m.pose) for _, m in base_msgs}
        if all(int(s) in by_stamp for s in stamps):
            base = np.array([by_stamp[int(s)] for s in stamps])
    times_s = (stamps - stamps[0]).astype(float) * 1e-9  # exact to the ns, whatever the epoch
    try:
        return JointTrajectory(times_s, names, positions, base, source=f"bag {path}")
    except TaskRecognitionError as err:
        raise BagError(str(err)) from err
