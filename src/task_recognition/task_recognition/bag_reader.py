"""One bag opened with rosbags' AnyReader (rosbag2 mcap or sqlite3, ROS 1 ``.bag``), every failure a one-line
:class:`~task_recognition.errors.BagError`; with ``salvage``, damaged bags read through
:mod:`~task_recognition.bag_salvage`. The recordings' own API (trajectories, ground truth) is
:mod:`task_recognition.bag`."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Iterator

from .bag_format import TopicInfo, absolute_topic, describe_error, typestore
from .bag_salvage import salvage as salvage_bag
from .bag_salvage import salvage_topics, storage_files
from .errors import BagError
from .joint_samples import RepairLog


class BagReader:
    """AnyReader on one bag with every rosbags failure turned into a one-line BagError.

    With ``salvage``, a bag that cannot be opened whole (a truncated mcap) is still entered: its topics come from
    its metadata and :meth:`deserialized` reads what :mod:`~task_recognition.bag_salvage` can."""

    def __init__(self, path: str | Path, salvage: bool = False) -> None:
        self.path = Path(path)
        self.salvage = salvage
        self._reader = None
        self._open_error: BaseException | None = None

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
            if self.salvage and storage_files(self.path)[0]:
                self._open_error = err
                return self
            msg = f"bag {self.path}: cannot open ({describe_error(err)})"
            raise BagError(msg) from err
        return self

    def _opened(self) -> Any:
        """The AnyReader (a one-line BagError if the bag could only be entered for salvage)."""
        if self._reader is None:
            msg = f"bag {self.path}: cannot open ({describe_error(self._open_error)})"
            raise BagError(msg) from self._open_error
        return self._reader

    def __exit__(self, *exc: object) -> None:
        if self._reader is not None:
            try:
                self._reader.close()
            except Exception:  # closing a damaged bag may fail again; the first error was already raised
                pass

    def topics(self) -> list[TopicInfo]:
        if self._reader is None:
            return salvage_topics(self.path)
        counts: dict[str, int] = {}
        types: dict[str, str] = {}
        for conn in self._reader.connections:
            counts[conn.topic] = counts.get(conn.topic, 0) + int(conn.msgcount)
            types[conn.topic] = conn.msgtype
        return [TopicInfo(name, types[name], counts[name]) for name in sorted(counts)]

    def require(self, topic: str, msgtype: str, option: str) -> TopicInfo:
        """The topic ``topic`` of type ``msgtype``, or a one-line BagError naming ``option`` and the candidates."""
        types = {t.name: t for t in self.topics()}
        info = types.get(absolute_topic(topic))
        if info is None:
            have = ", ".join(f"{t.name} ({t.msgtype})" for t in types.values()) or "none"
            msg = f"bag {self.path}: no topic {absolute_topic(topic)} (topics: {have})"
            raise BagError(msg)
        if info.msgtype != msgtype:
            others = [t.name for t in types.values() if t.msgtype == msgtype]
            hint = f"; {msgtype} topics: {', '.join(others)}" if others else f"; the bag has no {msgtype} topic"
            msg = f"bag {self.path}: {option} {info.name} is a {info.msgtype} topic, not {msgtype}{hint}"
            raise BagError(msg)
        return info

    def messages(self, topic: str, required: bool = True) -> Iterator[tuple[int, Any]]:
        """``(record time [ns], deserialized message)`` of ``topic`` in record order."""
        topic = absolute_topic(topic)
        connections = [c for c in self._opened().connections if c.topic == topic]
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
            msg = f"bag {self.path}: cannot read {topic} ({describe_error(err)})"
            raise BagError(msg) from err

    def deserialized(self, topics: list[str], salvage: bool = False,
                     log: RepairLog | None = None) -> Iterator[tuple[str, Any, int]]:
        """``(topic, message, record time [ns])`` of ``topics`` in record order. A damaged bag raises a BagError;
        with ``salvage`` what is readable is read past the damage (:mod:`~task_recognition.bag_salvage`: damaged
        mcap chunks and sqlite pages skipped, a truncated mcap read up to its end) and ``log`` says how much."""
        log = log if log is not None else RepairLog(str(self.path))
        if salvage and storage_files(self.path)[0]:
            if self._reader is None:
                log.add(f"salvage: the bag cannot be opened whole ({describe_error(self._open_error)})")
            yield from salvage_bag(self.path, set(topics), log)
            return
        self._opened()
        connections = [c for c in self._reader.connections if c.topic in set(topics)]
        try:
            for conn, t_ns, raw in self._reader.messages(connections=connections):
                yield conn.topic, self._reader.deserialize(raw, conn.msgtype), int(t_ns)
        except BagError:
            raise
        except Exception as err:
            if not salvage:
                msg = f"bag {self.path}: cannot read {', '.join(topics)} ({describe_error(err)}); --salvage analyses what is readable"
                raise BagError(msg) from err
            log.add(f"reading stopped at damage ({describe_error(err)})")

    def raw_messages(self, topics: list[str] | None = None) -> Iterator[tuple[str, str, int, bytes]]:
        """``(topic, type, record time [ns], CDR bytes)`` of ``topics`` (all if None), in record order.

        The bytes are the recorded serialisation, as ``rclpy`` publishes them (``Publisher.publish(bytes)``); the
        messages of a ROS 1 bag are converted to their ROS 2 Jazzy type (same fields, ``Header.seq`` dropped)
        and CDR-serialised.
        """
        wanted = None if topics is None else {absolute_topic(t) for t in topics}
        connections = [c for c in self._opened().connections if wanted is None or c.topic in wanted]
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
            msg = f"bag {self.path}: cannot read messages ({describe_error(err)})"
            raise BagError(msg) from err

    def time_range_ns(self) -> tuple[int, int]:
        """First and last record times of the bag [ns]."""
        reader = self._opened()
        return int(reader.start_time), int(reader.end_time)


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
