"""rosbag2 recordings of robot motions, written and read with rosbags (no ROS installation needed).

Topics (absolute names in bags):

* ``/joint_states`` — ``sensor_msgs/msg/JointState``: actuated joints by name, position [rad], velocity [rad/s];
* ``/base_pose`` — ``geometry_msgs/msg/PoseStamped``: the free-flyer placement in ``world``;
* ``/ground_truth`` — ``std_msgs/msg/String``: JSON of the executed task set (simulated motions only);
* any other topic through :meth:`BagWriter.write` (e.g. ``/mocap/bodies``, ``geometry_msgs/msg/PoseArray``).

Sample times come from the header stamps, which are also the bag's record times, so that a bag written twice
from the same data is byte-identical (mcap default; sqlite3 on request). mcap files are written by the ``mcap``
library with CRCs of every chunk, of the data section and of the summary (rosbags' own mcap writer leaves them
0, so damage could not be detected), in chunks of :data:`CHUNK_SIZE` bytes; each topic records the QoS it is
offered with (``offered_qos_profiles``: ``ground_truth`` transient_local, so that ``ros2 bag play`` latches it)
and the metadata says ``ros_distro: jazzy``. Every failure to read or write is a
one-line :class:`~task_recognition.errors.BagError` naming the bag and what is wrong.
"""

from __future__ import annotations

import json
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator, Mapping, Sequence

import numpy as np

from .errors import BagError, TaskRecognitionError, TrajectoryError
from .joint_samples import JointStateAssembler, RepairLog, SpikeFilter, base_step_check, finite_pose, joint_step_check
from .trajectory import JointTrajectory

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
        topic = _absolute(topic)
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

    def require(self, topic: str, msgtype: str, option: str) -> TopicInfo:
        """The topic ``topic`` of type ``msgtype``, or a one-line BagError naming ``option`` and the candidates."""
        types = {t.name: t for t in self.topics()}
        info = types.get(_absolute(topic))
        if info is None:
            have = ", ".join(f"{t.name} ({t.msgtype})" for t in types.values()) or "none"
            msg = f"bag {self.path}: no topic {_absolute(topic)} (topics: {have})"
            raise BagError(msg)
        if info.msgtype != msgtype:
            others = [t.name for t in types.values() if t.msgtype == msgtype]
            hint = f"; {msgtype} topics: {', '.join(others)}" if others else f"; the bag has no {msgtype} topic"
            msg = f"bag {self.path}: {option} {info.name} is a {info.msgtype} topic, not {msgtype}{hint}"
            raise BagError(msg)
        return info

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

    def deserialized(self, topics: list[str], salvage: bool = False,
                     log: RepairLog | None = None) -> Iterator[tuple[str, Any, int]]:
        """``(topic, message, record time [ns])`` of ``topics`` in record order. A damaged bag raises a BagError;
        with ``salvage`` the damaged mcap chunks are skipped (their CRC fails) and reading goes on after them,
        or for other storages reading stops at the first damage; either way ``log`` says so."""
        mcaps = sorted(self.path.glob("*.mcap")) if self.path.is_dir() else [self.path]
        if salvage and mcaps and all(p.suffix == ".mcap" for p in mcaps):
            for mcap_path in mcaps:
                yield from _salvage_mcap(mcap_path, set(topics), log if log is not None else RepairLog(str(self.path)))
            return
        connections = [c for c in self._reader.connections if c.topic in set(topics)]
        try:
            for conn, t_ns, raw in self._reader.messages(connections=connections):
                yield conn.topic, self._reader.deserialize(raw, conn.msgtype), int(t_ns)
        except BagError:
            raise
        except Exception as err:
            if not salvage:
                msg = f"bag {self.path}: cannot read {', '.join(topics)} ({_describe(err)}); --salvage analyses what is readable"
                raise BagError(msg) from err
            if log is not None:
                log.add(f"reading stopped at damage ({_describe(err)})")

    def raw_messages(self, topics: list[str] | None = None) -> Iterator[tuple[str, str, int, bytes]]:
        """``(topic, type, record time [ns], CDR bytes)`` of ``topics`` (all if None), in record order.

        The bytes are the recorded serialisation, as ``rclpy`` publishes them (``Publisher.publish(bytes)``); the
        messages of a ROS 1 bag are converted to their ROS 2 Jazzy type (same fields, ``Header.seq`` dropped)
        and CDR-serialised.
        """
        wanted = None if topics is None else {_absolute(t) for t in topics}
        connections = [c for c in self._reader.connections if wanted is None or c.topic in wanted]
        if not connections:
            return
        try:
            for conn, t_ns, raw in self._reader.messages(connections=connections):
                if not self._reader.is2:
                    raw = typestore().serialize_cdr(to_ros2(self._reader.deserialize(raw, conn.msgtype)), conn.msgtype)
                yield conn.topic, conn.msgtype, int(t_ns), bytes(raw)
        except BagError:
            raise
        except Exception as err:
            msg = f"bag {self.path}: cannot read messages ({_describe(err)})"
            raise BagError(msg) from err

    def time_range_ns(self) -> tuple[int, int]:
        """First and last record times of the bag [ns]."""
        return int(self._reader.start_time), int(self._reader.end_time)


def _salvage_mcap(path: Path, topics: set[str], log: RepairLog) -> Iterator[tuple[str, Any, int]]:
    """The readable messages of ``topics`` in the mcap file ``path``, chunk by chunk, each checked against its
    CRC: a damaged chunk is skipped (and counted). Chunks are located through the summary's chunk index when the
    file's end is intact, else by reading the records in sequence until the first damaged record frame."""
    from io import BytesIO

    from mcap.reader import make_reader
    from mcap.records import Channel, Chunk, Message, Schema
    from mcap.stream_reader import StreamReader, breakup_chunk

    schemas: dict[int, str] = {}
    channels: dict[int, tuple[str, str]] = {}
    skipped: list[Chunk] = []
    ts = typestore()

    def decode(records: Iterator[Any]) -> Iterator[tuple[str, Any, int]]:
        for record in records:
            if isinstance(record, Chunk):
                try:
                    inner = breakup_chunk(record, validate_crc=True)
                except Exception:  # CRC mismatch, or records inside the chunk that do not parse
                    skipped.append(record)
                    continue
                yield from decode(iter(inner))
            elif isinstance(record, Schema):
                schemas[record.id] = record.name
            elif isinstance(record, Channel):
                channels[record.id] = (record.topic, schemas.get(record.schema_id, ""))
            elif isinstance(record, Message) and record.channel_id in channels:
                topic, msgtype = channels[record.channel_id]
                if topic in topics:
                    try:
                        message = ts.deserialize_cdr(record.data, msgtype)
                    except Exception:
                        log.add("salvage: undecodable messages skipped")
                        continue
                    yield topic, message, int(record.log_time)

    with path.open("rb") as stream:
        try:
            summary = make_reader(stream).get_summary()
        except Exception:
            summary = None
        if summary is not None and summary.chunk_indexes:
            schemas.update({k: v.name for k, v in summary.schemas.items()})
            channels.update({k: (c.topic, schemas.get(c.schema_id, "")) for k, c in summary.channels.items()})
            for index in sorted(summary.chunk_indexes, key=lambda c: (c.message_start_time, c.chunk_start_offset)):
                stream.seek(index.chunk_start_offset)
                frame = BytesIO(stream.read(index.chunk_length))
                try:  # the chunk record alone (the frame holds nothing after it)
                    chunk = next(iter(StreamReader(frame, skip_magic=True, emit_chunks=True).records))
                except Exception:
                    chunk = None
                if not isinstance(chunk, Chunk):
                    log.add("salvage: damaged chunk frames skipped")
                    continue
                yield from decode(iter([chunk]))
        else:
            log.add(f"salvage: {path.name} has no readable summary: read in sequence up to the first damage")
            stream.seek(0)
            try:
                yield from decode(StreamReader(stream, emit_chunks=True).records)
            except Exception as err:  # a damaged record frame: nothing after it can be located
                log.add(f"salvage: reading stopped at a damaged record ({_describe(err)})")
    if skipped:
        log.add(f"salvage: {len(skipped)} damaged chunk(s) of {path.name} skipped (CRC mismatch)")


def to_ros2(message: Any) -> Any:
    """A rosbags message of a ROS 1 type as the ROS 2 Jazzy message of the same name: field by field, the fields
    ROS 2 dropped (``std_msgs/Header.seq``) left out; a type or field ROS 2 does not have is a BagError."""
    import dataclasses

    msgtype = message.__msgtype__
    cls = typestore().types.get(msgtype)
    if cls is None:
        msg = f"message type {msgtype} has no ROS 2 Jazzy counterpart"
        raise BagError(msg)
    values = {}
    for item in dataclasses.fields(cls):
        if item.name == "__msgtype__":
            continue
        if not hasattr(message, item.name):
            msg = f"{msgtype}: field {item.name!r} of the ROS 2 type is not in the ROS 1 message"
            raise BagError(msg)
        value = getattr(message, item.name)
        if hasattr(value, "__msgtype__"):
            value = to_ros2(value)
        elif isinstance(value, list) and value and hasattr(value[0], "__msgtype__"):
            value = [to_ros2(v) for v in value]
        values[item.name] = value
    return cls(**values)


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


def read_ground_truth(path: str | Path, topic: str = GROUND_TRUTH_TOPIC, salvage: bool = False) -> dict[str, Any] | None:
    """The JSON ground truth of a simulated motion (last message of ``topic``), or None if the bag has none
    (or, with ``salvage``, if it is not readable)."""
    with _Reader(path) as reader:
        last = None
        if _absolute(topic) in {t.name for t in reader.topics()}:
            for _, message, _ in reader.deserialized([_absolute(topic)], salvage=salvage):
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
    path: str | Path, topic: str = JOINT_STATES_TOPIC, base_topic: str | None = BASE_POSE_TOPIC,
    robot_joints: Sequence[str] | None = None, velocity_limits: Mapping[str, float] | None = None,
    salvage: bool = False,
) -> JointTrajectory:
    """The joint trajectory of a bag: one sample per header stamp, positions by name, base poses per stamp.

    ``times_s`` are the header stamps relative to the first one (the first sample is at 0 s). The columns are the
    joints named in the first messages (only those of ``robot_joints`` when given); ``velocity_limits`` (joint
    name → rad/s, e.g. from :meth:`RobotModel.velocity_limits`) enables the spike filters of joints and base. Messages are assembled and cleaned by
    :mod:`task_recognition.joint_samples`: what was repaired or dropped is in the trajectory's ``warnings``.

    Base poses are used when ``base_topic`` is present: joint samples without a base pose of the same stamp are
    dropped (and counted) if they are a few; if most have none, the trajectory has no base poses (the support
    foot then defines the base, see :func:`~task_recognition.trajectory.to_configurations`) and says so.
    """
    path = Path(path)
    stream = SampleStream(path, topic, base_topic, robot_joints, velocity_limits, salvage)
    stamps: list[int] = []
    rows: list[np.ndarray] = []
    base_by_stamp: dict[int, np.ndarray] = {}
    for kind, stamp_ns, value in stream:
        if kind == "joints":
            stamps.append(stamp_ns)
            rows.append(value)
        else:
            base_by_stamp[stamp_ns] = value
    stream.check_usable(len(stamps))
    stamp_array, positions, base = pair_base_poses(np.asarray(stamps, dtype=np.int64), np.asarray(rows, dtype=float),
                                                   base_by_stamp, stream.log, stream.base_topic)
    times_s = (stamp_array - stamp_array[0]).astype(float) * 1e-9  # exact to the ns, whatever the epoch
    try:
        return JointTrajectory(times_s, stream.joints, positions, base, source=f"bag {path}",
                               warnings=stream.log.warnings(), unknown_names=stream.unknown_names)
    except TaskRecognitionError as err:
        raise BagError(str(err)) from err


def pair_base_poses(stamps_ns: np.ndarray, positions: np.ndarray, base_by_stamp: Mapping[int, np.ndarray],
                    log: RepairLog, base_topic: str | None) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Joint samples with the base pose of their stamp: ``(stamps, positions, base poses or None)``.

    Samples without a pose of their stamp are dropped (and counted in ``log``) when they are at most
    :data:`MAX_BASELESS_SHARE` of them; beyond that no base pose is used (the support foot then defines the
    base) and ``log`` says so. No pose is ever borrowed from another stamp."""
    if not base_by_stamp:
        return stamps_ns, positions, None
    has = np.array([int(s) in base_by_stamp for s in stamps_ns], dtype=bool)
    missing = int((~has).sum())
    if missing > MAX_BASELESS_SHARE * stamps_ns.size or has.sum() < 3:
        log.add(f"base poses of {base_topic} not used: {missing} of {stamps_ns.size} joint samples have none of "
                "the same stamp (base reconstructed from the support foot)")
        return stamps_ns, positions, None
    if missing:
        first = float((stamps_ns[~has][0] - stamps_ns[0]) * 1e-9)
        log.add(f"samples dropped: no base pose of the same stamp on {base_topic}", first, count=missing)
        stamps_ns, positions = stamps_ns[has], positions[has]
    return stamps_ns, positions, np.array([base_by_stamp[int(s)] for s in stamps_ns])


MIN_USABLE_SHARE = 0.5  # fewer usable samples than this share of the stamps: the recording is refused
MAX_BASELESS_SHARE = 0.05  # joint samples without a base pose are dropped up to this share, else no base is used


class SampleStream:
    """The cleaned samples of a bag's JointState topic and base-pose topic, streamed in record order.

    Iterating yields ``("joints", stamp [ns], positions (n,))`` and ``("base", stamp [ns], [x, y, z, qx, qy,
    qz, qw])``; memory stays bounded whatever the bag's length (a few messages of look-ahead). ``joints``
    (the column names: the joints of the first messages, among ``robot_joints`` if given) is known after the
    first samples; ``log`` holds what was repaired or dropped, and the
    message counts are compared with the bag's metadata at the end: a bag that holds fewer messages than it
    says is a :class:`BagError`, or with ``salvage`` a warning saying how much was read.
    """

    def __init__(self, path: Path, topic: str, base_topic: str | None, robot_joints: Sequence[str] | None = None,
                 velocity_limits: Mapping[str, float] | None = None, salvage: bool = False) -> None:
        self.path = Path(path)
        self.topic = _absolute(topic)
        self.base_topic = _absolute(base_topic) if base_topic else None
        self.log = RepairLog(f"bag {self.path}")
        self.robot_joints = None if robot_joints is None else list(robot_joints)
        self._joints: list[str] | None = None
        self.velocity_limits = velocity_limits
        self.salvage = salvage
        self.read_counts: dict[str, int] = {}
        self.stamps = 0  # JointState stamps seen (usable or not)
        self._assembler: JointStateAssembler | None = None
        self.expected_counts: dict[str, int] = {}

    @property
    def joints(self) -> list[str]:
        return list(self._joints or [])

    @property
    def unknown_names(self) -> list[str]:
        """JointState names seen so far that are not joints of the robot (ignored)."""
        return list(self._assembler.ignored) if self._assembler is not None else []

    def __iter__(self) -> Iterator[tuple[str, int, np.ndarray]]:
        with _Reader(self.path) as reader:
            types = {t.name: t for t in reader.topics()}
            reader.require(self.topic, JOINT_STATE_TYPE, "--topic")
            wanted = [self.topic]
            if self.base_topic and self.base_topic in types:
                reader.require(self.base_topic, POSE_STAMPED_TYPE, "--base-topic")
                wanted.append(self.base_topic)
            self.expected_counts = {name: types[name].count for name in wanted}
            self.read_counts = dict.fromkeys(wanted, 0)
            yield from self._samples(reader, wanted)
        self._check_counts()

    def _samples(self, reader: "_Reader", wanted: list[str]) -> Iterator[tuple[str, int, np.ndarray]]:
        source = f"bag {self.path}"
        assembler = self._assembler = JointStateAssembler(None, self.log, among=self.robot_joints)
        base_filter = None if self.velocity_limits is None else \
            SpikeFilter(base_step_check, self.log, "base poses", f"{source}: {self.base_topic}")
        joint_filter: SpikeFilter | None = None
        record_time: dict[str, bool] = {}  # per topic: header stamps are 0, record times stand in for them
        t0_ns: int | None = None

        def joint_samples(samples: list[tuple[int, np.ndarray]]) -> Iterator[tuple[str, int, np.ndarray]]:
            nonlocal joint_filter
            for stamp_ns, row in samples:
                if self._joints is None:
                    self._joints = list(assembler.joints)
                if joint_filter is None and self.velocity_limits is not None:
                    joint_filter = SpikeFilter(joint_step_check(self._limits(), self.joints), self.log,
                                               "joint samples", f"{source}: {self.topic}", t0_ns)
                for stamp, value in [(stamp_ns, row)] if joint_filter is None else joint_filter.add(stamp_ns, row):
                    yield "joints", stamp, value

        try:
            for topic, message, t_ns in reader.deserialized(wanted, salvage=self.salvage, log=self.log):
                self.read_counts[topic] += 1
                stamp = _stamp_ns(message.header)
                if record_time.setdefault(topic, stamp == 0):
                    if stamp == 0 and self.read_counts[topic] == 1:
                        self.log.add(f"{topic}: header stamps are 0, record times used instead")
                    stamp = int(t_ns)
                if t0_ns is None:
                    t0_ns = assembler.t0_ns = stamp
                    if base_filter is not None:
                        base_filter.t0_ns = stamp
                if topic == self.topic:
                    yield from joint_samples(assembler.add(stamp, message.name, message.position))
                    continue
                pose = pose_to_xyzquat(message.pose)
                if not finite_pose(pose):
                    self.log.add(f"base poses dropped: non-finite value or zero quaternion on {topic}",
                                 (stamp - t0_ns) * 1e-9)
                    continue
                for stamp_ns, value in [(stamp, pose)] if base_filter is None else base_filter.add(stamp, pose):
                    yield "base", stamp_ns, value
            yield from joint_samples(assembler.flush())
            for stamp, value in [] if joint_filter is None else joint_filter.flush():
                yield "joints", stamp, value
            for stamp, value in [] if base_filter is None else base_filter.flush():
                yield "base", stamp, value
        except TrajectoryError as err:
            raise BagError(str(err)) from err
        if self._joints is None:
            self._joints = list(assembler.joints or [])
        self.stamps = assembler.stamps

    def check_usable(self, samples: int) -> None:
        """Refuse the recording (one-line BagError) when fewer than :data:`MIN_USABLE_SHARE` of its stamps gave
        a usable sample: what is left would not be the recorded motion."""
        if not samples or samples < MIN_USABLE_SHARE * self.stamps:
            msg = (f"bag {self.path}: {samples} of {self.stamps} samples of {self.topic} usable "
                   f"({self.log.main_reason()})")
            raise BagError(msg)

    def _limits(self) -> np.ndarray:
        return np.array([float(self.velocity_limits.get(name, np.inf)) for name in self.joints])

    def _check_counts(self) -> None:
        """Compare the messages read with the counts of the bag's metadata (a damaged bag holds fewer)."""
        short = {t: (self.read_counts[t], n) for t, n in self.expected_counts.items() if self.read_counts[t] < n}
        if not short:
            return
        text = ", ".join(f"{t}: {got} of {n} messages ({got / n:.0%})" for t, (got, n) in short.items())
        if not self.salvage:
            msg = f"bag {self.path}: damaged, readable {text}; --salvage analyses what is readable"
            raise BagError(msg)
        self.log.add(f"salvaged {text}")
